//! The relative-pose pipeline: detect features in both frames, match them, solve the two-view
//! geometry, recover metric scale from the altitude, and express the result in world axes.
//!
//! - Detectors: ORB (default), SIFT, AKAZE. Matchers: brute force (Hamming for the binary ORB
//!   and AKAZE descriptors, L2 for SIFT) or FLANN (LSH for binary, KD-trees for SIFT), both with
//!   Lowe's ratio test.
//! - Models: a **homography** (the ground is a plane at depth `altitude` with normal `(0,0,1)`
//!   in the predecessor's camera frame; `decomposeHomographyMat` gives `t/d`, and `d = altitude ·
//!   n_z`), or an **essential matrix** (five-point RANSAC, `recoverPose`, the matched points
//!   triangulated; a robust plane fitted to them gives the depth on the optical axis, and
//!   `altitude` over that depth is the scale). `Auto` fits both and chooses with ORB-SLAM's score
//!   ratio `R_H = S_H / (S_H + S_F)` (homography if `R_H > 0.45`).
//! - The predecessor's heading turns the camera-frame translation into world axes. The estimated
//!   rotation is checked against the two headings.
//!
//! The result is the position of the **current** drone relative to its **predecessor**:
//! `(dx, dy) = q_cur - q_pred` in world axes (x east, y north), `r = |(dx, dy)|` and
//! `θ = atan2(dy, dx)` normalised to **`[0, 2π)`** (east = 0, north = π/2).
//!
//! Module layers, each using only those before it: `options` (what the caller chooses),
//! `error`, `score` (ORB-SLAM's model scores), `plane` (the ground plane fitted to
//! triangulated points), `geometry` (the two-view models and their decompositions), `solve`
//! (choosing, solving and checking a model for the [`Pipeline`]: a child that implements some
//! of its methods), and this module (the [`Pipeline`] itself). `wire`, the wire encoding of
//! [`Features`] (what a predecessor on another host sends instead of its frame), is this
//! module's child: it reads and builds the private fields of `Features`.

mod attitude;
mod error;
mod geometry;
mod options;
mod plane;
mod score;
mod solve;
pub mod wire;

use std::fmt;

use nalgebra::Matrix3;
use opencv::core::{self, DMatch, Mat, Point2f, Ptr, Vector};
use opencv::features2d::{self, AKAZE, BFMatcher, FlannBasedMatcher, ORB, SIFT};
use opencv::flann;
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

pub use attitude::Attitudes;
/// Wraps an angle to `[-π, π)` (the controller's own function, so both agree at the edges).
pub use controller::wrap_pm_pi as wrap_pi;
pub use error::{Degeneracy, EstimateError, Frame, Rejected, Rejection};
pub use options::{
    Detector, Headings, Matcher, Model, ModelChoice, ParseOptionError, PipelineOptions,
};

use error::cv;
use solve::Points;
pub use wire::DecodeError;

use crate::camera::Camera;
use crate::image::ImageView;
/// Diagnostics of an estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Features in the predecessor's frame.
    pub keypoints_pred: usize,
    /// Features in the current frame.
    pub keypoints_cur: usize,
    /// Matches after the ratio test.
    pub matches: usize,
    /// Inliers of the chosen model.
    pub inliers: usize,
    /// The model the estimate came from (chosen by the score ratio under `Auto`).
    pub model: Model,
    /// The estimated matrix (homography or essential), row-major.
    pub matrix: [[f64; 3]; 3],
    /// ORB-SLAM's `R_H = S_H / (S_H + S_F)` when both models were fitted (`Auto`).
    pub homography_score_ratio: Option<f64>,
    /// `Auto` only: the model the score ratio chose first, when its solution was rejected and
    /// the estimate comes from the other model (`model`); `None` when no fallback happened.
    #[serde(default)]
    pub rejected: Option<Rejected>,
    /// Estimated relative yaw of the current camera (radians, counter-clockwise).
    pub rotation_rad: f64,
    /// Vertical component of the translation (metres, positive = current drone higher).
    pub dz: f64,
    /// Inlier correspondences `[u_pred, v_pred, u_cur, v_cur]` in pixels.
    pub inlier_pairs: Vec<[f32; 4]>,
}

/// The position of the current drone relative to its predecessor, in world axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelativeEstimate {
    /// East offset, metres (`x_cur - x_pred`).
    pub dx: f64,
    /// North offset, metres (`y_cur - y_pred`).
    pub dy: f64,
    /// Distance, metres.
    pub r: f64,
    /// Bearing in `[0, 2π)`, counter-clockwise from east.
    pub theta: f64,
    /// How the estimate was obtained.
    pub diagnostics: Diagnostics,
}

/// `atan2(dy, dx)` normalised to `[0, 2π)`.
pub fn bearing(dx: f64, dy: f64) -> f64 {
    controller::wrap_0_2pi(dy.atan2(dx))
}

/// Estimates the current drone's position relative to its predecessor from their frames.
/// Convenience for [`Pipeline::estimate`] with a fresh pipeline.
///
/// `altitude` is the height of the predecessor's camera above the ground it sees (metres; see
/// `Renderer::altitude_above_ground`).
pub fn estimate_relative(
    pred: ImageView<'_>,
    cur: ImageView<'_>,
    camera: &Camera,
    altitude: f64,
    headings: Headings,
    options: &PipelineOptions,
) -> Result<RelativeEstimate, EstimateError> {
    Pipeline::new(options)?.estimate(pred, cur, camera, altitude, headings)
}

/// A reusable pipeline: the OpenCV detector and matcher are created once.
pub struct Pipeline {
    options: PipelineOptions,
    detector: Ptr<features2d::Feature2D>,
    matcher: Ptr<features2d::DescriptorMatcher>,
}

impl fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Pipeline")
            .field("options", &self.options)
            .finish()
    }
}

/// The features of one frame: keypoints, descriptors and, when detected here, the grey levels
/// they came from.
///
/// Detected once by [`Pipeline::features`] and reusable by any number of
/// [`Pipeline::estimate_with`] calls, from any thread (`Features` is `Send + Sync`) and with any
/// pipeline of the same detector. [`Pipeline::estimate`] is exactly `features` on both frames
/// followed by `estimate_with`, so a cached frame gives bit-identical estimates.
///
/// [`Features::encode`] turns them into a packet for another host (ORB: 40 bytes a keypoint
/// instead of the frame), and [`Features::decode`] gives back the same features, without the
/// grey levels (see [`wire`]).
///
/// ```no_run
/// use vision::pipeline::Features;
/// use vision::{Camera, Environment, Headings, Pipeline, PipelineOptions, Pose, Renderer, Weather};
///
/// let renderer = Renderer::new(&Environment::Neighborhood, 7)?;
/// let camera = Camera::default();
/// let pred = renderer.render(&camera, &Pose::new(0.0, 0.0, 12.0, 0.0), &Weather::default())?;
/// let mut pipeline = Pipeline::new(&PipelineOptions::default())?;
/// // The predecessor's features once ...
/// let pred_features: Features = pipeline.features(pred.view())?;
/// for x in [2.0, 4.0, 6.0] {
///     let cur = renderer.render(&camera, &Pose::new(x, 0.0, 12.0, 0.0), &Weather::default())?;
///     // ... and only the current frame's per estimate.
///     let cur_features = pipeline.features(cur.view())?;
///     let est = pipeline.estimate_with(&pred_features, &cur_features, &camera, 12.0, Headings::same(0.0))?;
///     println!("r = {:.2} m", est.r);
/// }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Features {
    /// Keypoint positions, pixels (OpenCV's `KeyPoint` is a C++ object; only `pt` is used).
    points: Vec<Point2f>,
    descriptors: Mat,
    /// The grey levels (only `subpixel` reads them); `None` when decoded from a packet.
    gray: Option<Vec<u8>>,
    width: i32,
    height: i32,
    detector: Detector,
}

impl fmt::Debug for Features {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Features")
            .field("keypoints", &self.points.len())
            .field("descriptors", &self.descriptors.rows())
            .field("width", &self.width)
            .field("height", &self.height)
            .field("detector", &self.detector)
            .finish()
    }
}

impl Features {
    /// Number of keypoints found.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no keypoint was found.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Width of the frame, pixels.
    pub fn width(&self) -> u32 {
        self.width as u32
    }

    /// Height of the frame, pixels.
    pub fn height(&self) -> u32 {
        self.height as u32
    }

    /// The detector that found them (only a pipeline of the same detector can match them).
    pub fn detector(&self) -> Detector {
        self.detector
    }

    /// Whether they carry the frame's grey levels (detected here) or not (decoded from a
    /// packet, [`Features::decode`]): sub-pixel refinement needs them.
    pub fn has_pixels(&self) -> bool {
        self.gray.is_some()
    }
}

impl Pipeline {
    /// Creates the detector and the matcher.
    pub fn new(options: &PipelineOptions) -> Result<Pipeline, EstimateError> {
        let ratio = options.ratio;
        if !(ratio.is_finite() && ratio > 0.0 && ratio <= 1.0) {
            return Err(EstimateError::InvalidInput {
                what: "ratio",
                value: ratio,
                expected: "a number in (0, 1]",
            });
        }
        let n = options.max_features.clamp(1, 100_000) as i32;
        let detector: Ptr<features2d::Feature2D> = match options.detector {
            Detector::Orb => ORB::create(
                n,
                1.2,
                8,
                31,
                0,
                2,
                features2d::ORB_ScoreType::HARRIS_SCORE,
                31,
                20,
            )
            .map_err(cv("creating ORB"))?
            .into(),
            Detector::Sift => SIFT::create(n, 3, 0.04, 10.0, 1.6)
                .map_err(cv("creating SIFT"))?
                .into(),
            Detector::Akaze => AKAZE::create_def().map_err(cv("creating AKAZE"))?.into(),
        };
        let matcher: Ptr<features2d::DescriptorMatcher> =
            match (options.matcher, options.detector.binary()) {
                (Matcher::BruteForce, true) => BFMatcher::create(core::NORM_HAMMING, false)
                    .map_err(cv("creating the BF matcher"))?
                    .into(),
                (Matcher::BruteForce, false) => BFMatcher::create(core::NORM_L2, false)
                    .map_err(cv("creating the BF matcher"))?
                    .into(),
                (Matcher::Flann, true) => {
                    let index: Ptr<flann::IndexParams> = Ptr::new(
                        flann::LshIndexParams::new(12, 20, 2)
                            .map_err(cv("creating LSH parameters"))?,
                    )
                    .into();
                    let search = Ptr::new(
                        flann::SearchParams::new_1(32, 0.0, true)
                            .map_err(cv("creating FLANN search parameters"))?,
                    );
                    Ptr::new(
                        FlannBasedMatcher::new(&index, &search)
                            .map_err(cv("creating the FLANN matcher"))?,
                    )
                    .into()
                }
                (Matcher::Flann, false) => FlannBasedMatcher::create()
                    .map_err(cv("creating the FLANN matcher"))?
                    .into(),
            };
        Ok(Pipeline {
            options: options.clone(),
            detector,
            matcher,
        })
    }

    /// The options it was built with.
    pub fn options(&self) -> &PipelineOptions {
        &self.options
    }

    /// Detects the features of one frame (any size; [`Pipeline::estimate_with`] checks it
    /// against the camera). Fails only when OpenCV does: a frame with too few features is
    /// reported by `estimate_with`, which knows which frame it is.
    pub fn features(&mut self, view: ImageView<'_>) -> Result<Features, EstimateError> {
        let gray = gray_like_opencv(view).map_err(cv("converting the frame to grey"))?;
        let mut keypoints = Vector::new();
        let mut descriptors = Mat::default();
        {
            let mat =
                Mat::new_rows_cols_with_data(view.height() as i32, view.width() as i32, &gray)
                    .map_err(cv("wrapping the frame"))?;
            self.detector
                .detect_and_compute(
                    &mat,
                    &core::no_array(),
                    &mut keypoints,
                    &mut descriptors,
                    false,
                )
                .map_err(cv("detecting features"))?;
        }
        let points: Vec<Point2f> = keypoints.iter().map(|k| k.pt()).collect();
        check_descriptors(&descriptors, points.len(), self.options.detector)?;
        Ok(Features {
            points,
            descriptors,
            gray: Some(gray),
            width: view.width() as i32,
            height: view.height() as i32,
            detector: self.options.detector,
        })
    }

    /// `TooFewFeatures` unless a frame's features are enough to match.
    fn check_features(&self, f: &Features, frame: Frame) -> Result<(), EstimateError> {
        let needed = self.options.min_features.max(2);
        if f.points.len() < needed || f.descriptors.rows() < needed as i32 {
            return Err(EstimateError::TooFewFeatures {
                frame,
                found: f.points.len(),
                needed,
            });
        }
        Ok(())
    }

    /// Matches with Lowe's ratio test; returns (pred points, cur points).
    fn matches(
        &mut self,
        a: &Features,
        b: &Features,
    ) -> Result<(Vec<Point2f>, Vec<Point2f>), EstimateError> {
        let mut knn: Vector<Vector<DMatch>> = Vector::new();
        self.matcher
            .knn_train_match(
                &a.descriptors,
                &b.descriptors,
                &mut knn,
                2,
                &core::no_array(),
                false,
            )
            .map_err(cv("matching descriptors"))?;
        let (mut p1, mut p2) = (Vec::new(), Vec::new());
        for pair in knn.iter() {
            if pair.len() < 2 {
                continue;
            }
            let (m, n) = (
                pair.get(0).map_err(cv("reading matches"))?,
                pair.get(1).map_err(cv("reading matches"))?,
            );
            if f64::from(m.distance) < self.options.ratio * f64::from(n.distance) {
                let point = |f: &Features, idx: i32| {
                    usize::try_from(idx)
                        .ok()
                        .and_then(|i| f.points.get(i).copied())
                        .ok_or_else(|| {
                            cv("reading keypoints")(opencv::Error::new(
                                core::StsOutOfRange,
                                format!("match index {idx} of {} keypoints", f.points.len()),
                            ))
                        })
                };
                p1.push(point(a, m.query_idx)?);
                p2.push(point(b, m.train_idx)?);
            }
        }
        Ok((p1, p2))
    }

    /// Estimates the current drone's position relative to its predecessor (see the module docs).
    ///
    /// The same as [`Pipeline::features`] on both frames followed by
    /// [`Pipeline::estimate_with`] (one code path), except that the current frame is not
    /// searched when the predecessor's has too few features.
    pub fn estimate(
        &mut self,
        pred: ImageView<'_>,
        cur: ImageView<'_>,
        camera: &Camera,
        altitude: f64,
        headings: Headings,
    ) -> Result<RelativeEstimate, EstimateError> {
        self.estimate_tilted(pred, cur, camera, altitude, headings, Attitudes::LEVEL)
    }

    /// [`Pipeline::estimate`] for frames taken with the camera attitudes `attitudes` (see
    /// [`Pipeline::estimate_with_attitudes`]).
    pub fn estimate_tilted(
        &mut self,
        pred: ImageView<'_>,
        cur: ImageView<'_>,
        camera: &Camera,
        altitude: f64,
        headings: Headings,
        attitudes: Attitudes,
    ) -> Result<RelativeEstimate, EstimateError> {
        validate_inputs(
            camera,
            [
                (Frame::Pred, pred.width(), pred.height()),
                (Frame::Cur, cur.width(), cur.height()),
            ],
            altitude,
            headings,
        )?;
        let fa = self.features(pred)?;
        self.check_features(&fa, Frame::Pred)?;
        let fb = self.features(cur)?;
        self.estimate_with_attitudes(&fa, &fb, camera, altitude, headings, attitudes)
    }

    /// Estimates the current drone's position relative to its predecessor from features
    /// detected earlier by [`Pipeline::features`] (e.g. the predecessor's once for many current
    /// frames). Gives exactly what [`Pipeline::estimate`] gives for the frames they came from.
    ///
    /// Errors: `FrameSize` when a frame is not the camera's size, `FeaturesMismatch` when the
    /// features come from another detector, and every error of `estimate`.
    pub fn estimate_with(
        &mut self,
        fa: &Features,
        fb: &Features,
        camera: &Camera,
        altitude: f64,
        headings: Headings,
    ) -> Result<RelativeEstimate, EstimateError> {
        self.estimate_with_attitudes(fa, fb, camera, altitude, headings, Attitudes::LEVEL)
    }

    /// [`Pipeline::estimate_with`] for frames taken with the camera attitudes `attitudes` (the
    /// IMUs' roll and pitch). With [`PipelineOptions::use_attitude`] the matched points are
    /// de-rotated to level cameras before the geometry is solved (the diagnostics' inlier
    /// pairs are then in level-camera pixels); without it the attitudes are ignored, as if
    /// both cameras were level.
    pub fn estimate_with_attitudes(
        &mut self,
        fa: &Features,
        fb: &Features,
        camera: &Camera,
        altitude: f64,
        headings: Headings,
        attitudes: Attitudes,
    ) -> Result<RelativeEstimate, EstimateError> {
        validate_inputs(
            camera,
            [
                (Frame::Pred, fa.width(), fa.height()),
                (Frame::Cur, fb.width(), fb.height()),
            ],
            altitude,
            headings,
        )?;
        for (frame, f) in [(Frame::Pred, fa), (Frame::Cur, fb)] {
            if f.detector != self.options.detector {
                return Err(EstimateError::FeaturesMismatch {
                    frame,
                    features: f.detector,
                    pipeline: self.options.detector,
                });
            }
        }
        self.check_features(fa, Frame::Pred)?;
        self.check_features(fb, Frame::Cur)?;
        let (mut p1, mut p2) = self.matches(fa, fb)?;
        let needed = self.options.min_matches.max(8);
        if self.options.subpixel && p1.len() >= needed {
            refine_subpixel(fa, Frame::Pred, &mut p1)?;
            refine_subpixel(fb, Frame::Cur, &mut p2)?;
        }
        if p1.len() < needed {
            return Err(EstimateError::TooFewMatches {
                found: p1.len(),
                needed,
            });
        }
        if self.options.use_attitude {
            attitude::derotate(&mut p1, camera, &attitudes.pred);
            attitude::derotate(&mut p2, camera, &attitudes.cur);
        }
        let k = Mat::from_slice_2d(&camera.intrinsics())
            .map_err(cv("building the intrinsic matrix"))?;
        let kk = Matrix3::from_row_slice(camera.intrinsics().as_flattened());
        let v1: Vector<Point2f> = p1.iter().copied().collect();
        let v2: Vector<Point2f> = p2.iter().copied().collect();
        let points = Points {
            v1: &v1,
            v2: &v2,
            p1: &p1,
            p2: &p2,
        };
        let camera_k = (&k, kk);
        let (model, score_ratio, fits) = self.choose_model(points, camera_k)?;
        let (model, (solved, dx, dy), rejected) =
            self.solve_chosen(model, &fits, points, camera_k, altitude, headings)?;
        let r = dx.hypot(dy);
        let inlier_pairs: Vec<[f32; 4]> = p1
            .iter()
            .zip(&p2)
            .zip(&solved.inliers)
            .filter(|(_, inl)| **inl)
            .map(|((a, b), _)| [a.x, a.y, b.x, b.y])
            .collect();
        tracing::debug!(model = %model, inliers = inlier_pairs.len(), matches = p1.len(), r, "relative pose estimated");
        Ok(RelativeEstimate {
            dx,
            dy,
            r,
            theta: bearing(dx, dy),
            diagnostics: Diagnostics {
                keypoints_pred: fa.points.len(),
                keypoints_cur: fb.points.len(),
                matches: p1.len(),
                inliers: inlier_pairs.len(),
                model,
                // nalgebra gives columns: the transpose's are the rows.
                matrix: solved.matrix.transpose().into(),
                homography_score_ratio: score_ratio,
                rejected,
                rotation_rad: solved.yaw,
                dz: -solved.centre.z,
                inlier_pairs,
            },
        })
    }
}

/// Checks the camera, the frames' sizes against it, the altitude and the headings.
fn validate_inputs(
    camera: &Camera,
    frames: [(Frame, u32, u32); 2],
    altitude: f64,
    headings: Headings,
) -> Result<(), EstimateError> {
    camera.validate().map_err(|_| EstimateError::InvalidInput {
        what: "camera field of view or resolution",
        value: camera.hfov_deg,
        expected: "a valid camera",
    })?;
    for (frame, width, height) in frames {
        if width != camera.width || height != camera.height {
            return Err(EstimateError::FrameSize {
                frame,
                width,
                height,
                expected_width: camera.width,
                expected_height: camera.height,
            });
        }
    }
    if !(altitude.is_finite() && altitude > 0.0) {
        return Err(EstimateError::InvalidInput {
            what: "altitude",
            value: altitude,
            expected: "a positive number of metres",
        });
    }
    for (what, value) in [
        ("predecessor heading", headings.pred_rad),
        ("current heading", headings.cur_rad),
    ] {
        if !value.is_finite() {
            return Err(EstimateError::InvalidInput {
                what,
                value,
                expected: "a finite angle in radians",
            });
        }
    }
    Ok(())
}

/// Grey levels exactly as OpenCV's `cvtColor(RGB2GRAY)` computes them (so results match
/// OpenCV pipelines written in other languages bit for bit).
fn gray_like_opencv(view: ImageView<'_>) -> opencv::Result<Vec<u8>> {
    let flat = Mat::from_slice(view.data())?;
    let rgb = flat.reshape(3, view.height() as i32)?;
    let mut gray = Mat::default();
    imgproc::cvt_color(&rgb, &mut gray, imgproc::COLOR_RGB2GRAY, 0)?;
    Ok(gray.data_bytes()?.to_vec())
}

/// That the detector gave one descriptor per keypoint, in a continuous matrix of the shape the
/// wire encoding expects (`wire::descriptor_shape`), or none at all.
fn check_descriptors(d: &Mat, keypoints: usize, detector: Detector) -> Result<(), EstimateError> {
    let (float, cols) = wire::descriptor_shape(detector);
    let typ = if float { core::CV_32F } else { core::CV_8U };
    let rows = usize::try_from(d.rows()).unwrap_or(0);
    let empty = keypoints == 0 && rows == 0;
    if empty
        || (rows == keypoints && d.cols() as usize == cols && d.typ() == typ && d.is_continuous())
    {
        return Ok(());
    }
    Err(cv("checking the descriptors")(opencv::Error::new(
        core::StsBadSize,
        format!(
            "{detector} gave {keypoints} keypoints and a {}x{} descriptor matrix of type {}, expected {keypoints}x{cols} of type {typ}",
            d.rows(),
            d.cols(),
            d.typ()
        ),
    )))
}

/// Refines points in place with `cornerSubPix`; points that move more than 1 px are kept.
fn refine_subpixel(
    f: &Features,
    frame: Frame,
    points: &mut [Point2f],
) -> Result<(), EstimateError> {
    let gray = f.gray.as_deref().ok_or(EstimateError::NoPixels { frame })?;
    let mat =
        Mat::new_rows_cols_with_data(f.height, f.width, gray).map_err(cv("wrapping the frame"))?;
    let mut refined: Vector<Point2f> = points.iter().copied().collect();
    let criteria =
        core::TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 20, 0.01)
            .map_err(cv("building termination criteria"))?;
    imgproc::corner_sub_pix(
        &mat,
        &mut refined,
        core::Size::new(2, 2),
        core::Size::new(-1, -1),
        criteria,
    )
    .map_err(cv("refining keypoints"))?;
    for (p, q) in points.iter_mut().zip(refined.iter()) {
        if q.x.is_finite() && q.y.is_finite() && (q.x - p.x).hypot(q.y - p.y) <= 1.0 {
            *p = q;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{PI, TAU};

    use super::*;

    #[test]
    fn bearing_is_in_zero_to_two_pi_with_east_zero_and_north_half_pi() {
        assert_eq!(bearing(1.0, 0.0), 0.0);
        assert!((bearing(0.0, 1.0) - PI / 2.0).abs() < 1e-12);
        assert!((bearing(-1.0, 0.0) - PI).abs() < 1e-12);
        assert!((bearing(0.0, -1.0) - 1.5 * PI).abs() < 1e-12);
        assert!((0.0..TAU).contains(&bearing(1.0, -1e-300)));
    }
}
