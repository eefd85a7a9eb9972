//! The sampler: the predecessor hovers at the origin, the follower at a seeded uniform point of
//! the annulus `r_min..r_max`; both frames are rendered and the OpenCV pipeline estimates the
//! relative position. One [`Row`](crate::calibrate::data::Row) per sample.

use super::data::Row;
use controller::trial_seed;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::cell::RefCell;
use std::f64::consts::TAU;
use std::time::Instant;
use vision::pipeline::Features;
use vision::{
    Camera, Environment, EstimateError, Headings, Image, Pipeline, PipelineOptions, Pose,
    RelativeEstimate, RenderError, Renderer, Weather,
};

/// Sampling failed (not the estimate: a failed estimate is a row with a failure reason).
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    /// The annulus is not `0 < r_min < r_max`, finite.
    #[error("annulus r_min = {r_min}, r_max = {r_max}: expected finite 0 < r_min < r_max")]
    Annulus {
        /// Inner radius.
        r_min: f64,
        /// Outer radius.
        r_max: f64,
    },
    /// The renderer could not be built.
    #[error("cannot build the {env} renderer")]
    Renderer {
        /// The environment's name (`neighborhood`, `mountains`, `karst`, `image`).
        env: String,
        /// Why [`Renderer::new`] refused it (e.g. an `image` orthophoto cannot be read).
        #[source]
        source: Box<RenderError>,
    },
    /// A frame could not be rendered (e.g. the altitude is below the terrain).
    #[error(
        "cannot render the {which} frame of sample {index} in {env} at fog {fog} (x = {x} m, y = {y} m)"
    )]
    Render {
        /// Which drone's frame: `predecessor` or `follower`.
        which: &'static str,
        /// The sample's index in its group (0 for the predecessor's frame, rendered once).
        index: u64,
        /// The group's environment name.
        env: String,
        /// The group's fog level.
        fog: f64,
        /// East position, metres.
        x: f64,
        /// North position, metres.
        y: f64,
        /// Why the renderer refused the frame.
        #[source]
        source: Box<RenderError>,
    },
    /// The OpenCV pipeline could not be set up.
    #[error("cannot set up the vision pipeline")]
    Pipeline(#[source] Box<EstimateError>),
}

/// A true relative position `(r, θ)` drawn uniformly (by area) from the annulus
/// `r_min <= r <= r_max`: a pure function of `(seed, index)`, so every environment and fog level
/// sees the same positions.
pub fn position(seed: u64, index: u64, r_min: f64, r_max: f64) -> (f64, f64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(trial_seed(seed, index as usize));
    let u: f64 = rng.random();
    let r = (r_min * r_min + u * (r_max * r_max - r_min * r_min)).sqrt();
    let theta: f64 = rng.random_range(0.0..TAU);
    (r.clamp(r_min, r_max), theta)
}

/// Everything one (environment, fog) group of samples shares.
#[derive(Debug)]
pub struct Group<'a> {
    renderer: &'a Renderer,
    env: String,
    camera: Camera,
    weather: Weather,
    options: PipelineOptions,
    seed: u64,
    altitude: f64,
    r_min: f64,
    r_max: f64,
    pred: Image,
    /// The predecessor's features, detected once for the whole group.
    pred_features: Features,
    pred_altitude: f64,
}

thread_local! {
    static PIPELINE: RefCell<Option<(PipelineOptions, Pipeline)>> = const { RefCell::new(None) };
}

/// What one (environment, fog) group is sampled with; the study builds one per fog level.
#[derive(Debug, Clone)]
pub struct GroupSpec {
    /// Camera of both drones.
    pub camera: Camera,
    /// Fog level (the rest of the weather is the default).
    pub fog: f64,
    /// Pipeline options.
    pub options: PipelineOptions,
    /// Study seed: positions and scene.
    pub seed: u64,
    /// Altitude of both drones above the datum, metres.
    pub altitude: f64,
    /// Inner radius of the annulus, metres.
    pub r_min: f64,
    /// Outer radius of the annulus, metres.
    pub r_max: f64,
}

impl<'a> Group<'a> {
    /// Renders the predecessor's frame and detects its features once; samples then render and
    /// detect only the follower (`Pipeline::estimate_with`, bit-identical to
    /// `Pipeline::estimate`).
    pub fn new(renderer: &'a Renderer, spec: &GroupSpec) -> Result<Group<'a>, SampleError> {
        if !(spec.r_min.is_finite()
            && spec.r_max.is_finite()
            && spec.r_min > 0.0
            && spec.r_min < spec.r_max)
        {
            return Err(SampleError::Annulus {
                r_min: spec.r_min,
                r_max: spec.r_max,
            });
        }
        let env = renderer.environment().name().to_string();
        let weather = Weather::with_fog(spec.fog);
        let pose = Pose::new(0.0, 0.0, spec.altitude, 0.0);
        let pred = renderer
            .render(&spec.camera, &pose, &weather)
            .map_err(|source| SampleError::Render {
                which: "predecessor",
                index: 0,
                env: env.clone(),
                fog: spec.fog,
                x: pose.x,
                y: pose.y,
                source: Box::new(source),
            })?;
        let pred_altitude = renderer.altitude_above_ground(&spec.camera, &pose);
        let pred_features = with_pipeline(&spec.options, |p| {
            p.features(pred.view())
                .map_err(|e| SampleError::Pipeline(Box::new(e)))
        })??;
        Ok(Group {
            renderer,
            env,
            camera: spec.camera,
            weather,
            options: spec.options.clone(),
            seed: spec.seed,
            altitude: spec.altitude,
            r_min: spec.r_min,
            r_max: spec.r_max,
            pred,
            pred_features,
            pred_altitude,
        })
    }

    /// The predecessor's frame.
    pub fn pred_frame(&self) -> &Image {
        &self.pred
    }

    /// Renders the follower at `(x, y)` and estimates its position relative to the origin.
    pub fn estimate_at(
        &self,
        index: u64,
        x: f64,
        y: f64,
    ) -> Result<(Image, Result<RelativeEstimate, EstimateError>), SampleError> {
        let pose = Pose::new(x, y, self.altitude, 0.0);
        let cur = self
            .renderer
            .render(&self.camera, &pose, &self.weather)
            .map_err(|source| SampleError::Render {
                which: "follower",
                index,
                env: self.env.clone(),
                fog: self.weather.fog,
                x,
                y,
                source: Box::new(source),
            })?;
        let est = with_pipeline(&self.options, |p| {
            p.features(cur.view()).and_then(|cur_features| {
                p.estimate_with(
                    &self.pred_features,
                    &cur_features,
                    &self.camera,
                    self.pred_altitude,
                    Headings::same(0.0),
                )
            })
        })?;
        Ok((cur, est))
    }

    /// Sample `index`: its seeded position, both frames, the estimate, one row.
    pub fn sample(&self, index: u64) -> Result<Row, SampleError> {
        let start = Instant::now();
        let (r, theta) = position(self.seed, index, self.r_min, self.r_max);
        let (x, y) = (r * theta.cos(), r * theta.sin());
        let (_, est) = self.estimate_at(index, x, y)?;
        let mut row = estimate_row(
            SampleAt {
                index,
                env: &self.env,
                fog: self.weather.fog,
                seed: self.seed,
                altitude: self.altitude,
                r,
                theta,
            },
            &est,
        );
        row.millis = start.elapsed().as_secs_f64() * 1e3;
        Ok(row)
    }
}

/// Runs `f` with this thread's pipeline for `options` (built on first use, rebuilt when the
/// options change): one OpenCV detector and matcher per worker thread.
fn with_pipeline<T>(
    options: &PipelineOptions,
    f: impl FnOnce(&mut Pipeline) -> T,
) -> Result<T, SampleError> {
    PIPELINE.with(|cell| {
        let mut slot = cell.borrow_mut();
        match &mut *slot {
            Some((o, pipeline)) if o == options => Ok(f(pipeline)),
            _ => {
                let mut pipeline =
                    Pipeline::new(options).map_err(|e| SampleError::Pipeline(Box::new(e)))?;
                let out = f(&mut pipeline);
                *slot = Some((options.clone(), pipeline));
                Ok(out)
            }
        }
    })
}

/// Builds the renderer of an environment.
pub fn renderer(env: &Environment, seed: u64) -> Result<Renderer, SampleError> {
    Renderer::new(env, seed).map_err(|source| SampleError::Renderer {
        env: env.name().to_string(),
        source: Box::new(source),
    })
}

/// The short failure code written to the `failure` column.
pub fn failure_code(e: &EstimateError) -> &'static str {
    match e {
        EstimateError::FrameSize { .. } => "frame_size",
        EstimateError::InvalidInput { .. } => "invalid_input",
        EstimateError::TooFewFeatures { .. } => "too_few_features",
        EstimateError::TooFewMatches { .. } => "too_few_matches",
        EstimateError::TooFewInliers { .. } => "too_few_inliers",
        EstimateError::Degenerate { .. } => "degenerate",
        EstimateError::BothModelsRejected { .. } => "both_models_rejected",
        EstimateError::FeaturesMismatch { .. } => "features_mismatch",
        EstimateError::NoPixels { .. } => "no_pixels",
        EstimateError::OpenCv { .. } => "opencv",
    }
}

/// Where a sample was taken: its group, its seeded index and its true polar position.
#[derive(Debug, Clone, Copy)]
pub struct SampleAt<'a> {
    /// Sample index inside its group.
    pub index: u64,
    /// Environment name.
    pub env: &'a str,
    /// Fog level.
    pub fog: f64,
    /// The group's seed.
    pub seed: u64,
    /// Flight altitude (m).
    pub altitude: f64,
    /// True distance (m).
    pub r: f64,
    /// True bearing (rad).
    pub theta: f64,
}

/// The CSV row of one sample and its estimate (or failure); `millis` is left 0 for the caller.
pub fn estimate_row(at: SampleAt<'_>, est: &Result<RelativeEstimate, EstimateError>) -> Row {
    let SampleAt {
        index,
        env,
        fog,
        seed,
        altitude,
        r,
        theta,
    } = at;
    let (x, y) = (r * theta.cos(), r * theta.sin());
    let mut row = Row {
        index,
        env: env.to_string(),
        fog,
        seed,
        altitude,
        r,
        theta,
        x,
        y,
        r_hat: None,
        theta_hat: None,
        x_hat: None,
        y_hat: None,
        failure: None,
        failure_detail: None,
        keypoints_pred: None,
        keypoints_cur: None,
        matches: None,
        inliers: None,
        model: None,
        millis: 0.0,
        fallback: None,
    };
    match est {
        Ok(e) => {
            let d = &e.diagnostics;
            row.r_hat = Some(e.r);
            row.theta_hat = Some(e.theta);
            row.x_hat = Some(e.dx);
            row.y_hat = Some(e.dy);
            row.keypoints_pred = Some(d.keypoints_pred as u64);
            row.keypoints_cur = Some(d.keypoints_cur as u64);
            row.matches = Some(d.matches as u64);
            row.inliers = Some(d.inliers as u64);
            row.model = Some(d.model.to_string().to_lowercase());
            row.fallback = Some(d.rejected.is_some());
        }
        Err(e) => fill_failure(&mut row, e),
    }
    row
}

fn fill_failure(row: &mut Row, e: &EstimateError) {
    row.failure = Some(failure_code(e).to_string());
    row.failure_detail = Some(e.to_string());
    match e {
        EstimateError::TooFewFeatures { frame, found, .. } => match frame {
            vision::Frame::Pred => row.keypoints_pred = Some(*found as u64),
            vision::Frame::Cur => row.keypoints_cur = Some(*found as u64),
        },
        EstimateError::TooFewMatches { found, .. } => row.matches = Some(*found as u64),
        EstimateError::TooFewInliers {
            model,
            found,
            matches,
            ..
        } => {
            row.inliers = Some(*found as u64);
            row.matches = Some(*matches as u64);
            row.model = Some(model.to_string().to_lowercase());
        }
        EstimateError::Degenerate { model, .. } => {
            row.model = Some(model.to_string().to_lowercase());
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn positions_lie_in_the_annulus_and_depend_only_on_seed_and_index(
            seed in any::<u64>(), index in 0u64..1_000_000, r_min in 0.5f64..5.0, width in 0.1f64..30.0,
        ) {
            let r_max = r_min + width;
            let (r, t) = position(seed, index, r_min, r_max);
            prop_assert!((r_min..=r_max).contains(&r), "r = {r}");
            prop_assert!((0.0..TAU).contains(&t), "theta = {t}");
            prop_assert_eq!(position(seed, index, r_min, r_max), (r, t));
        }
    }

    #[test]
    fn positions_are_uniform_by_area() {
        // Uniform by area in 2..20: P(r <= 11) = (11² - 2²) / (20² - 2²) ≈ 0.2955. With
        // n = 20 000, σ = 0.0032; the bound 0.015 is 4.6 σ, and a bias of 8 % (0.024) fails.
        let n = 20_000;
        let inside = (0..n)
            .filter(|i| position(7, *i, 2.0, 20.0).0 <= 11.0)
            .count();
        let frac = inside as f64 / n as f64;
        assert!((frac - 117.0 / 396.0).abs() < 0.015, "{frac}");
    }

    #[test]
    fn an_inverted_annulus_is_an_error_naming_both_radii() {
        let r = renderer(&Environment::Neighborhood, 1).expect("renderer");
        let spec = GroupSpec {
            camera: Camera::default(),
            fog: 0.0,
            options: PipelineOptions::default(),
            seed: 1,
            altitude: 12.0,
            r_min: 20.0,
            r_max: 2.0,
        };
        let e = Group::new(&r, &spec).expect_err("inverted");
        assert!(e.to_string().contains("r_min = 20"), "{e}");
    }
}
