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

use std::f64::consts::{PI, TAU};
use std::fmt;
use std::str::FromStr;

use opencv::calib3d;
use opencv::core::{self, DMatch, Mat, Point2f, Ptr, Vector};
use opencv::features2d::{self, AKAZE, BFMatcher, FlannBasedMatcher, ORB, SIFT};
use opencv::flann;
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::image::ImageView;

/// A feature detector and descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Detector {
    /// Oriented FAST and rotated BRIEF (binary descriptors).
    #[default]
    Orb,
    /// Scale-invariant feature transform (float descriptors).
    Sift,
    /// Accelerated KAZE (binary MLDB descriptors).
    Akaze,
}

impl Detector {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Detector::Orb => "orb",
            Detector::Sift => "sift",
            Detector::Akaze => "akaze",
        }
    }
    fn binary(self) -> bool {
        !matches!(self, Detector::Sift)
    }
}

impl fmt::Display for Detector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Detector {
    type Err = ParseOptionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "orb" => Ok(Detector::Orb),
            "sift" => Ok(Detector::Sift),
            "akaze" => Ok(Detector::Akaze),
            _ => Err(ParseOptionError {
                option: "detector",
                given: s.to_string(),
                expected: "orb, sift or akaze",
            }),
        }
    }
}

/// How descriptors are matched (both with Lowe's ratio test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Matcher {
    /// Exhaustive search (Hamming or L2).
    #[default]
    BruteForce,
    /// Approximate search (FLANN: LSH for binary, KD-trees for float descriptors).
    Flann,
}

impl FromStr for Matcher {
    type Err = ParseOptionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "bf" | "bruteforce" | "brute-force" => Ok(Matcher::BruteForce),
            "flann" => Ok(Matcher::Flann),
            _ => Err(ParseOptionError {
                option: "matcher",
                given: s.to_string(),
                expected: "bf or flann",
            }),
        }
    }
}

/// Which two-view model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelChoice {
    /// Fit both and choose by ORB-SLAM's score ratio.
    #[default]
    Auto,
    /// Always the homography.
    Homography,
    /// Always the essential matrix.
    Essential,
}

impl FromStr for ModelChoice {
    type Err = ParseOptionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(ModelChoice::Auto),
            "homography" | "h" => Ok(ModelChoice::Homography),
            "essential" | "e" => Ok(ModelChoice::Essential),
            _ => Err(ParseOptionError {
                option: "model",
                given: s.to_string(),
                expected: "auto, homography or essential",
            }),
        }
    }
}

/// The model an estimate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// Plane-induced homography.
    Homography,
    /// Essential matrix.
    Essential,
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Model::Homography => "homography",
            Model::Essential => "essential",
        })
    }
}

/// An option string was not recognised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown {option} `{given}`: expected {expected}")]
pub struct ParseOptionError {
    /// The option.
    pub option: &'static str,
    /// What was given.
    pub given: String,
    /// What is accepted.
    pub expected: &'static str,
}

/// Settings of the pipeline. `PipelineOptions::default()` is ORB, brute force, automatic model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineOptions {
    /// Feature detector.
    pub detector: Detector,
    /// Matcher.
    pub matcher: Matcher,
    /// Model.
    pub model: ModelChoice,
    /// At most this many features per image.
    pub max_features: u32,
    /// Lowe's ratio: keep a match if its distance is below `ratio` × the second best's.
    pub ratio: f64,
    /// RANSAC threshold of the homography, pixels.
    pub homography_ransac_px: f64,
    /// RANSAC threshold of the essential matrix (Sampson distance), pixels.
    pub essential_ransac_px: f64,
    /// Fewest features per image.
    pub min_features: usize,
    /// Fewest matches after the ratio test.
    pub min_matches: usize,
    /// Fewest model inliers.
    pub min_inliers: usize,
    /// `Auto` picks the homography when `S_H / (S_H + S_F)` exceeds this.
    pub homography_score_threshold: f64,
    /// Largest accepted difference between the estimated rotation and the headings' one, radians.
    pub max_rotation_error_rad: f64,
    /// Refine matched keypoints to sub-pixel accuracy (`cornerSubPix`, 5×5 window; a point
    /// that moves more than 1 px keeps its detected position).
    pub subpixel: bool,
    /// Essential model: after five-point RANSAC and recoverPose, fix the rotation to the
    /// headings' (the cameras are level) and re-estimate only the translation direction.
    pub known_rotation: bool,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            detector: Detector::Orb,
            matcher: Matcher::BruteForce,
            model: ModelChoice::Auto,
            max_features: 2000,
            ratio: 0.75,
            homography_ransac_px: 2.0,
            essential_ransac_px: 1.0,
            min_features: 8,
            min_matches: 8,
            min_inliers: 8,
            homography_score_threshold: 0.45,
            max_rotation_error_rad: 0.2,
            subpixel: false,
            known_rotation: true,
        }
    }
}

impl PipelineOptions {
    /// The defaults with another detector.
    pub fn with_detector(detector: Detector) -> PipelineOptions {
        PipelineOptions {
            detector,
            ..PipelineOptions::default()
        }
    }
}

/// The headings (radians, counter-clockwise from east) of the predecessor and the current drone,
/// from their IMUs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Headings {
    /// Predecessor's heading.
    pub pred_rad: f64,
    /// Current drone's heading.
    pub cur_rad: f64,
}

impl Headings {
    /// Both drones share one heading.
    pub fn same(heading_rad: f64) -> Headings {
        Headings {
            pred_rad: heading_rad,
            cur_rad: heading_rad,
        }
    }
}

/// Which of the two frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The predecessor's frame.
    Pred,
    /// The current drone's frame.
    Cur,
}

impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Frame::Pred => "predecessor",
            Frame::Cur => "current",
        })
    }
}

/// Why the geometry gave no usable estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum Degeneracy {
    /// OpenCV returned no model (all samples degenerate).
    NoModel,
    /// No decomposition has the ground in front of the camera with a near-vertical normal.
    NoPhysicalSolution,
    /// The estimated rotation contradicts the headings.
    RotationDisagrees {
        /// Estimated relative yaw, radians.
        estimated_rad: f64,
        /// The headings' relative yaw, radians.
        expected_rad: f64,
    },
    /// The triangulated ground points do not determine a depth on the optical axis.
    NoGroundDepth,
    /// The translation is (numerically) zero, so no direction is defined.
    NoTranslation,
    /// A result was not finite.
    NotFinite,
}

impl fmt::Display for Degeneracy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Degeneracy::NoModel => f.write_str("RANSAC found no model"),
            Degeneracy::NoPhysicalSolution => {
                f.write_str("no decomposition puts the ground plane in front of the camera")
            }
            Degeneracy::RotationDisagrees {
                estimated_rad,
                expected_rad,
            } => write!(
                f,
                "estimated relative yaw {:.1}° contradicts the headings' {:.1}°",
                estimated_rad.to_degrees(),
                expected_rad.to_degrees()
            ),
            Degeneracy::NoGroundDepth => {
                f.write_str("the triangulated points give no ground depth")
            }
            Degeneracy::NoTranslation => {
                f.write_str("the translation is zero, so its direction is undefined")
            }
            Degeneracy::NotFinite => f.write_str("the estimate is not finite"),
        }
    }
}

/// Why `estimate_relative` gave no estimate. Never a NaN, never a silent zero.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// A frame's size differs from the camera's resolution.
    #[error("{frame} frame is {width}x{height}, the camera is {expected_width}x{expected_height}")]
    FrameSize {
        /// Which frame.
        frame: Frame,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The camera's width.
        expected_width: u32,
        /// The camera's height.
        expected_height: u32,
    },
    /// A numeric input is invalid.
    #[error("{what} = {value} is invalid: expected {expected}")]
    InvalidInput {
        /// The input.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Too few features in a frame.
    #[error("too few features in the {frame} frame: {found} found, {needed} needed")]
    TooFewFeatures {
        /// Which frame.
        frame: Frame,
        /// Found.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// Too few matches survive the ratio test.
    #[error("too few matches: {found} after the ratio test, {needed} needed")]
    TooFewMatches {
        /// Found.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// Too few inliers of the chosen model.
    #[error("too few {model} inliers: {found} of {matches} matches, {needed} needed")]
    TooFewInliers {
        /// The model.
        model: Model,
        /// Inliers.
        found: usize,
        /// Matches.
        matches: usize,
        /// Needed.
        needed: usize,
    },
    /// The geometry is degenerate.
    #[error("degenerate {model} geometry: {reason}")]
    Degenerate {
        /// The model.
        model: Model,
        /// Why.
        reason: Degeneracy,
    },
    /// Features given to [`Pipeline::estimate_with`] come from another detector.
    #[error("the {frame} frame's features come from {features}, this pipeline uses {pipeline}")]
    FeaturesMismatch {
        /// Which frame.
        frame: Frame,
        /// The detector of the features.
        features: Detector,
        /// The pipeline's detector.
        pipeline: Detector,
    },
    /// An OpenCV call failed.
    #[error("OpenCV failed while {stage}")]
    OpenCv {
        /// What was being done.
        stage: &'static str,
        /// OpenCV's error.
        #[source]
        source: opencv::Error,
    },
}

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
    /// The chosen model.
    pub model: Model,
    /// The estimated matrix (homography or essential), row-major.
    pub matrix: [[f64; 3]; 3],
    /// ORB-SLAM's `R_H = S_H / (S_H + S_F)` when both models were fitted (`Auto`).
    pub homography_score_ratio: Option<f64>,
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
    let t = dy.atan2(dx);
    let t = if t < 0.0 { t + TAU } else { t };
    if t >= TAU { 0.0 } else { t }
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

fn cv(stage: &'static str) -> impl FnOnce(opencv::Error) -> EstimateError {
    move |source| EstimateError::OpenCv { stage, source }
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

/// The features of one frame: keypoints, descriptors and the grey levels they came from.
///
/// Detected once by [`Pipeline::features`] and reusable by any number of
/// [`Pipeline::estimate_with`] calls, from any thread (`Features` is `Send + Sync`) and with any
/// pipeline of the same detector. [`Pipeline::estimate`] is exactly `features` on both frames
/// followed by `estimate_with`, so a cached frame gives bit-identical estimates.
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
    gray: Vec<u8>,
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

    /// The options.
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
        let points = keypoints.iter().map(|k| k.pt()).collect();
        Ok(Features {
            points,
            descriptors,
            gray,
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
        self.estimate_with(&fa, &fb, camera, altitude, headings)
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
            refine_subpixel(fa, &mut p1)?;
            refine_subpixel(fb, &mut p2)?;
        }
        if p1.len() < needed {
            return Err(EstimateError::TooFewMatches {
                found: p1.len(),
                needed,
            });
        }
        let k = Mat::from_slice_2d(&camera.intrinsics())
            .map_err(cv("building the intrinsic matrix"))?;
        let v1: Vector<Point2f> = p1.iter().copied().collect();
        let v2: Vector<Point2f> = p2.iter().copied().collect();
        let expected_yaw = wrap_pi(headings.cur_rad - headings.pred_rad);

        // `Auto` fits both models to choose; the chosen fit is then used as it is (OpenCV's
        // RANSAC is seeded per call, so fitting again would give the same model).
        let (model, score_ratio, fitted_h, fitted_e) = match self.options.model {
            ModelChoice::Homography => (Model::Homography, None, None, None),
            ModelChoice::Essential => (Model::Essential, None, None, None),
            ModelChoice::Auto => {
                let h = fit_homography(&v1, &v2, self.options.homography_ransac_px)?;
                let e = fit_essential(&v1, &v2, &k, self.options.essential_ransac_px)?;
                let kk = camera.intrinsics();
                let s_h = h
                    .as_ref()
                    .map_or(0.0, |h| score_homography(&h.matrix, &p1, &p2));
                let s_f = e.as_ref().map_or(0.0, |e| {
                    score_fundamental(&fundamental_from_essential(&e.matrix, &kk), &p1, &p2)
                });
                let ratio = if s_h + s_f > 0.0 {
                    s_h / (s_h + s_f)
                } else {
                    0.5
                };
                let model = if ratio > self.options.homography_score_threshold {
                    Model::Homography
                } else {
                    Model::Essential
                };
                (model, Some(ratio), Some(h), Some(e))
            }
        };
        let solved = match model {
            Model::Homography => {
                let h = match fitted_h {
                    Some(h) => h,
                    None => fit_homography(&v1, &v2, self.options.homography_ransac_px)?,
                }
                .ok_or(EstimateError::Degenerate {
                    model,
                    reason: Degeneracy::NoModel,
                })?;
                self.check_inliers(model, h.inliers.iter().filter(|&&b| b).count(), p1.len())?;
                solve_homography(
                    &h,
                    (&v1, &v2),
                    &k,
                    altitude,
                    expected_yaw,
                    self.options
                        .known_rotation
                        .then(|| (rotation_z(expected_yaw), camera.intrinsics())),
                )?
            }
            Model::Essential => {
                let e = match fitted_e {
                    Some(e) => e,
                    None => fit_essential(&v1, &v2, &k, self.options.essential_ransac_px)?,
                }
                .ok_or(EstimateError::Degenerate {
                    model,
                    reason: Degeneracy::NoModel,
                })?;
                self.check_inliers(model, e.inliers.iter().filter(|&&b| b).count(), p1.len())?;
                solve_essential(
                    &e,
                    &v1,
                    &v2,
                    &k,
                    altitude,
                    self.options.min_inliers,
                    self.options
                        .known_rotation
                        .then(|| (rotation_z(expected_yaw), camera.intrinsics())),
                )?
            }
        };
        let yaw_err = wrap_pi(solved.yaw - expected_yaw).abs();
        if yaw_err > self.options.max_rotation_error_rad {
            return Err(EstimateError::Degenerate {
                model,
                reason: Degeneracy::RotationDisagrees {
                    estimated_rad: solved.yaw,
                    expected_rad: expected_yaw,
                },
            });
        }
        // Camera-1 frame: x right, y back, z down. Body: forward = -y, right = x.
        let (f, s) = (-solved.centre[1], solved.centre[0]);
        let (sn, cs) = headings.pred_rad.sin_cos();
        let dx = f * cs + s * sn;
        let dy = f * sn - s * cs;
        let r = dx.hypot(dy);
        if !(dx.is_finite() && dy.is_finite() && solved.centre[2].is_finite()) {
            return Err(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NotFinite,
            });
        }
        if r < 1e-6 {
            return Err(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NoTranslation,
            });
        }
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
                matrix: solved.matrix,
                homography_score_ratio: score_ratio,
                rotation_rad: solved.yaw,
                dz: -solved.centre[2],
                inlier_pairs,
            },
        })
    }

    fn check_inliers(
        &self,
        model: Model,
        found: usize,
        matches: usize,
    ) -> Result<(), EstimateError> {
        let needed = self.options.min_inliers.max(5);
        if found < needed {
            return Err(EstimateError::TooFewInliers {
                model,
                found,
                matches,
                needed,
            });
        }
        Ok(())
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

/// Refines points in place with `cornerSubPix`; points that move more than 1 px are kept.
fn refine_subpixel(f: &Features, points: &mut [Point2f]) -> Result<(), EstimateError> {
    let mat = Mat::new_rows_cols_with_data(f.height, f.width, &f.gray)
        .map_err(cv("wrapping the frame"))?;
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

/// The headings' camera rotation and the intrinsics, when the rotation is taken as known.
type KnownRotation = Option<([[f64; 3]; 3], [[f64; 3]; 3])>;

/// A fitted model with its RANSAC inlier mask.
struct Fit {
    matrix: [[f64; 3]; 3],
    mat: Mat,
    inliers: Vec<bool>,
}

/// The solved pose: camera-2 centre in camera-1 coordinates (metres), relative yaw, inliers.
struct Solved {
    centre: [f64; 3],
    yaw: f64,
    matrix: [[f64; 3]; 3],
    inliers: Vec<bool>,
}

fn mat3(m: &Mat, row0: i32) -> Result<[[f64; 3]; 3], opencv::Error> {
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = *m.at_2d::<f64>(row0 + r as i32, c as i32)?;
        }
    }
    Ok(out)
}

fn mask_vec(mask: &Mat, n: usize) -> Result<Vec<bool>, opencv::Error> {
    let mut out = Vec::with_capacity(n);
    let data = mask.data_bytes()?;
    for i in 0..n {
        out.push(data.get(i).copied().unwrap_or(0) != 0);
    }
    Ok(out)
}

fn fit_homography(
    p1: &Vector<Point2f>,
    p2: &Vector<Point2f>,
    px: f64,
) -> Result<Option<Fit>, EstimateError> {
    let mut mask = Mat::default();
    let h = calib3d::find_homography_ext(p1, p2, calib3d::RANSAC, px, &mut mask, 2000, 0.995)
        .map_err(cv("fitting the homography"))?;
    if h.empty() || h.rows() != 3 {
        return Ok(None);
    }
    let matrix = mat3(&h, 0).map_err(cv("reading the homography"))?;
    if matrix.iter().flatten().any(|v| !v.is_finite()) {
        return Ok(None);
    }
    let inliers = mask_vec(&mask, p1.len()).map_err(cv("reading the homography mask"))?;
    Ok(Some(Fit {
        matrix,
        mat: h,
        inliers,
    }))
}

fn fit_essential(
    p1: &Vector<Point2f>,
    p2: &Vector<Point2f>,
    k: &Mat,
    px: f64,
) -> Result<Option<Fit>, EstimateError> {
    let mut mask = Mat::default();
    let e = calib3d::find_essential_mat(
        p1,
        p2,
        k,
        calib3d::USAC_ACCURATE,
        0.999,
        px,
        1000,
        &mut mask,
    )
    .map_err(cv("fitting the essential matrix"))?;
    if e.empty() || e.rows() < 3 || e.cols() != 3 {
        return Ok(None);
    }
    let e3 = if e.rows() > 3 {
        e.row_range(&core::Range::new(0, 3).map_err(cv("slicing E"))?)
            .map_err(cv("slicing E"))?
            .try_clone()
            .map_err(cv("slicing E"))?
    } else {
        e
    };
    let matrix = mat3(&e3, 0).map_err(cv("reading the essential matrix"))?;
    if matrix.iter().flatten().any(|v| !v.is_finite()) {
        return Ok(None);
    }
    let inliers = mask_vec(&mask, p1.len()).map_err(cv("reading the essential mask"))?;
    Ok(Some(Fit {
        matrix,
        mat: e3,
        inliers,
    }))
}

fn solve_homography(
    h: &Fit,
    (p1, p2): (&Vector<Point2f>, &Vector<Point2f>),
    k: &Mat,
    altitude: f64,
    expected_yaw: f64,
    known_rotation: KnownRotation,
) -> Result<Solved, EstimateError> {
    let model = Model::Homography;
    let mut rs: Vector<Mat> = Vector::new();
    let mut ts: Vector<Mat> = Vector::new();
    let mut ns: Vector<Mat> = Vector::new();
    calib3d::decompose_homography_mat(&h.mat, k, &mut rs, &mut ts, &mut ns)
        .map_err(cv("decomposing the homography"))?;
    // Best: normal closest to the camera axis, then rotation closest to the headings.
    let mut best: Option<(f64, [f64; 3], Solved)> = None;
    for i in 0..rs.len() {
        let r = mat3(&rs.get(i).map_err(cv("reading rotations"))?, 0)
            .map_err(cv("reading rotations"))?;
        let t = vec3(&ts.get(i).map_err(cv("reading translations"))?)
            .map_err(cv("reading translations"))?;
        let n = vec3(&ns.get(i).map_err(cv("reading normals"))?).map_err(cv("reading normals"))?;
        if n[2] <= 0.5 {
            continue;
        }
        let yaw = r[1][0].atan2(r[0][0]);
        let cost = (1.0 - n[2]) + 0.1 * wrap_pi(yaw - expected_yaw).abs();
        let d = altitude * n[2];
        let tm = [t[0] * d, t[1] * d, t[2] * d];
        let centre = neg_rt_t(&r, &tm);
        if best.as_ref().is_none_or(|(c, _, _)| cost < *c) {
            best = Some((
                cost,
                t,
                Solved {
                    centre,
                    yaw,
                    matrix: h.matrix,
                    inliers: h.inliers.clone(),
                },
            ));
        }
    }
    let (_, t_hint, mut solved) = best.ok_or(EstimateError::Degenerate {
        model,
        reason: Degeneracy::NoPhysicalSolution,
    })?;
    if let Some((r_imu, kk)) = known_rotation
        && let Some((t_ref, xyz)) =
            refine_translation(&r_imu, &t_hint, p1, p2, &solved.inliers, &kk)
        && let Some(z0) = ground_depth_on_axis(&xyz)
    {
        let scale = altitude / z0;
        let tm = [t_ref[0] * scale, t_ref[1] * scale, t_ref[2] * scale];
        solved.centre = neg_rt_t(&r_imu, &tm);
    }
    Ok(solved)
}

fn solve_essential(
    e: &Fit,
    p1: &Vector<Point2f>,
    p2: &Vector<Point2f>,
    k: &Mat,
    altitude: f64,
    min_inliers: usize,
    known_rotation: KnownRotation,
) -> Result<Solved, EstimateError> {
    let model = Model::Essential;
    let mut r = Mat::default();
    let mut t = Mat::default();
    let mut mask = Mat::from_exact_iter(e.inliers.iter().map(|&b| u8::from(b) * 255))
        .map_err(cv("building the pose mask"))?;
    let mut points = Mat::default();
    let good = calib3d::recover_pose_triangulated(
        &e.mat,
        p1,
        p2,
        k,
        &mut r,
        &mut t,
        1000.0,
        &mut mask,
        &mut points,
    )
    .map_err(cv("recovering the pose"))?;
    if (good as usize) < min_inliers.max(5) {
        return Err(EstimateError::TooFewInliers {
            model,
            found: good.max(0) as usize,
            matches: p1.len(),
            needed: min_inliers.max(5),
        });
    }
    let r = mat3(&r, 0).map_err(cv("reading the rotation"))?;
    let t = vec3(&t).map_err(cv("reading the translation"))?;
    let inliers = mask_vec(&mask, p1.len()).map_err(cv("reading the pose mask"))?;
    let yaw = r[1][0].atan2(r[0][0]);
    if let Some((r_imu, kk)) = known_rotation {
        // The rotation is known from the headings: re-estimate only the translation direction
        // (2 degrees of freedom instead of 5) and triangulate with it.
        if let Some((t_ref, xyz)) = refine_translation(&r_imu, &t, p1, p2, &inliers, &kk) {
            let z0 = ground_depth_on_axis(&xyz).ok_or(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NoGroundDepth,
            })?;
            let scale = altitude / z0;
            let tm = [t_ref[0] * scale, t_ref[1] * scale, t_ref[2] * scale];
            return Ok(Solved {
                centre: neg_rt_t(&r_imu, &tm),
                yaw,
                matrix: e.matrix,
                inliers,
            });
        }
    }
    // Triangulated points (4 x N, homogeneous, camera-1 frame, unit baseline).
    let mut xyz = Vec::new();
    for (i, &inl) in inliers.iter().enumerate() {
        if !inl {
            continue;
        }
        let w = points_at(&points, 3, i)?;
        if w.abs() < 1e-12 {
            continue;
        }
        let p = [
            points_at(&points, 0, i)? / w,
            points_at(&points, 1, i)? / w,
            points_at(&points, 2, i)? / w,
        ];
        if p.iter().all(|v| v.is_finite()) && p[2] > 0.0 {
            xyz.push(p);
        }
    }
    let z0 = ground_depth_on_axis(&xyz).ok_or(EstimateError::Degenerate {
        model,
        reason: Degeneracy::NoGroundDepth,
    })?;
    let scale = altitude / z0;
    let tm = [t[0] * scale, t[1] * scale, t[2] * scale];
    Ok(Solved {
        centre: neg_rt_t(&r, &tm),
        yaw,
        matrix: e.matrix,
        inliers,
    })
}

/// The camera rotation of a relative yaw `yaw` (camera z points down, so a counter-clockwise
/// turn seen from above is a rotation by `yaw` about camera z): `X₂ = R X₁ + t`.
fn rotation_z(yaw: f64) -> [[f64; 3]; 3] {
    let (s, c) = yaw.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (cyclic Jacobi).
#[allow(clippy::needless_range_loop)] // index arithmetic mirrors the textbook rotation
fn smallest_eigenvector(mut a: [[f64; 3]; 3]) -> Option<[f64; 3]> {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let i = (0..3).min_by(|&x, &y| a[x][x].total_cmp(&a[y][y]))?;
    let e = [v[0][i], v[1][i], v[2][i]];
    let n = dot(e, e).sqrt();
    (n > 0.0 && n.is_finite()).then(|| [e[0] / n, e[1] / n, e[2] / n])
}

/// With the rotation `r` known, the epipolar constraint `t · (R x₁ × x₂) = 0` is linear in `t`:
/// `t` is the smallest eigenvector of `Σ nᵢ nᵢᵀ` (`nᵢ` the normalised constraint rows), refitted
/// once without the rows whose angular residual exceeds 3× the median. The sign follows
/// `t_hint` (recoverPose's cheirality-checked translation). Returns the unit translation and
/// the inliers triangulated in the first camera's frame.
fn refine_translation(
    r: &[[f64; 3]; 3],
    t_hint: &[f64; 3],
    p1: &Vector<Point2f>,
    p2: &Vector<Point2f>,
    inliers: &[bool],
    k: &[[f64; 3]; 3],
) -> Option<([f64; 3], Vec<[f64; 3]>)> {
    let (f, cx, cy) = (k[0][0], k[0][2], k[1][2]);
    let norm = |p: Point2f| [(f64::from(p.x) - cx) / f, (f64::from(p.y) - cy) / f, 1.0];
    let mut pairs = Vec::new();
    for (i, &inl) in inliers.iter().enumerate() {
        if inl {
            let (a, b) = (p1.get(i).ok()?, p2.get(i).ok()?);
            let x1 = norm(a);
            pairs.push((x1, mat_vec(r, x1), norm(b)));
        }
    }
    if pairs.len() < 8 {
        return None;
    }
    let rows: Vec<[f64; 3]> = pairs
        .iter()
        .map(|(_, a, b)| {
            let n = cross(*a, *b);
            let l = dot(n, n).sqrt().max(1e-12);
            [n[0] / l, n[1] / l, n[2] / l]
        })
        .collect();
    let solve = |keep: &[bool]| {
        let mut m = [[0.0; 3]; 3];
        for (row, _) in rows.iter().zip(keep).filter(|(_, k)| **k) {
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += row[i] * row[j];
                }
            }
        }
        smallest_eigenvector(m)
    };
    let mut t = solve(&vec![true; rows.len()])?;
    let mut res: Vec<f64> = rows.iter().map(|row| dot(*row, t).abs()).collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = 3.0 * sorted[sorted.len() / 2].max(1e-9);
    let keep: Vec<bool> = res.iter().map(|&e| e <= limit).collect();
    if keep.iter().filter(|k| **k).count() >= 8 {
        t = solve(&keep)?;
        res = rows.iter().map(|row| dot(*row, t).abs()).collect();
    }
    if dot(t, *t_hint) < 0.0 {
        t = [-t[0], -t[1], -t[2]];
    }
    // Triangulate: Z₁ a - Z₂ b = -t (least squares in Z₁, Z₂).
    let mut xyz = Vec::new();
    for ((x1, a, b), e) in pairs.iter().zip(&res) {
        if *e > limit {
            continue;
        }
        let (aa, ab, bb) = (dot(*a, *a), dot(*a, *b), dot(*b, *b));
        let (at, bt) = (dot(*a, t), dot(*b, t));
        let det = aa * bb - ab * ab;
        if det.abs() < 1e-12 {
            continue;
        }
        let z1 = (-at * bb + ab * bt) / det;
        let z2 = (aa * bt - ab * at) / det;
        if z1 > 0.0 && z2 > 0.0 && z1.is_finite() {
            xyz.push([x1[0] * z1, x1[1] * z1, z1]);
        }
    }
    Some((t, xyz))
}

fn points_at(points: &Mat, row: i32, col: usize) -> Result<f64, EstimateError> {
    let v = if points.depth() == core::CV_32F {
        f64::from(
            *points
                .at_2d::<f32>(row, col as i32)
                .map_err(cv("reading triangulated points"))?,
        )
    } else {
        *points
            .at_2d::<f64>(row, col as i32)
            .map_err(cv("reading triangulated points"))?
    };
    Ok(v)
}

/// Depth on the optical axis of the ground, from triangulated points (camera-1 frame).
///
/// Up to three planes `z = a + b x + c y` are extracted one after the other by RANSAC (inliers
/// within 5 % of the depth; 300 samples from a fixed-seed generator, so the result is
/// deterministic) and refined by least squares; each must hold at least 20 % of the points.
/// The ground is the **deepest** of them on the optical axis (`a`): raised structures (pillar
/// tops, roofs) are nearer to the camera than the ground around them.
pub(crate) fn ground_depth_on_axis(points: &[[f64; 3]]) -> Option<f64> {
    use rand::{Rng, SeedableRng};
    let n = points.len();
    if n < 5 {
        return None;
    }
    let min_support = (n / 5).max(5);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0x5EED ^ n as u64);
    let mut remaining: Vec<usize> = (0..n).collect();
    let mut best_depth: Option<f64> = None;
    let is_inlier = |c: &[f64; 3], p: &[f64; 3]| {
        (p[2] - (c[0] + c[1] * p[0] + c[2] * p[1])).abs() < 0.05 * p[2]
    };
    for _ in 0..3 {
        if remaining.len() < min_support {
            break;
        }
        let mut best: Option<([f64; 3], usize)> = None;
        for _ in 0..300 {
            let i = remaining[rng.random_range(0..remaining.len())];
            let j = remaining[rng.random_range(0..remaining.len())];
            let k = remaining[rng.random_range(0..remaining.len())];
            if i == j || j == k || i == k {
                continue;
            }
            let Some(c) = fit_plane(&[&points[i], &points[j], &points[k]]) else {
                continue;
            };
            let count = remaining
                .iter()
                .filter(|&&m| is_inlier(&c, &points[m]))
                .count();
            if best.is_none_or(|(_, b)| count > b) {
                best = Some((c, count));
            }
        }
        let Some((mut c, _)) = best else { break };
        for _ in 0..2 {
            let sel: Vec<&[f64; 3]> = remaining
                .iter()
                .map(|&m| &points[m])
                .filter(|p| is_inlier(&c, p))
                .collect();
            if sel.len() < 3 {
                break;
            }
            match fit_plane(&sel) {
                Some(refined) => c = refined,
                None => break,
            }
        }
        let (inl, rest): (Vec<usize>, Vec<usize>) =
            remaining.iter().partition(|&&m| is_inlier(&c, &points[m]));
        if inl.len() < min_support {
            break;
        }
        if c[0].is_finite() && c[0] > 0.0 && best_depth.is_none_or(|d| c[0] > d) {
            best_depth = Some(c[0]);
        }
        remaining = rest;
    }
    best_depth
}

/// Least squares `z = a + b x + c y` via the 3x3 normal equations.
fn fit_plane(points: &[&[f64; 3]]) -> Option<[f64; 3]> {
    let mut m = [[0.0; 3]; 3];
    let mut rhs = [0.0; 3];
    for p in points {
        let row = [1.0, p[0], p[1]];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            rhs[i] += row[i] * p[2];
        }
    }
    solve3(m, rhs)
}

fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = b[i];
        }
        *o = det(&mk) / d;
    }
    Some(out)
}

fn vec3(m: &Mat) -> Result<[f64; 3], opencv::Error> {
    let total = m.total();
    let mut out = [0.0; 3];
    for (i, v) in out.iter_mut().enumerate().take(total.min(3)) {
        *v = if m.rows() >= 3 {
            *m.at_2d::<f64>(i as i32, 0)?
        } else {
            *m.at_2d::<f64>(0, i as i32)?
        };
    }
    Ok(out)
}

/// `-Rᵀ t`: the second camera's centre in the first camera's frame.
fn neg_rt_t(r: &[[f64; 3]; 3], t: &[f64; 3]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for (j, cj) in c.iter_mut().enumerate() {
        *cj = -(r[0][j] * t[0] + r[1][j] * t[1] + r[2][j] * t[2]);
    }
    c
}

/// Wraps an angle to `[-π, π)`.
pub fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

fn apply_h(h: &[[f64; 3]; 3], p: Point2f) -> Option<(f64, f64)> {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    if w.abs() < 1e-12 {
        return None;
    }
    Some((
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w,
    ))
}

fn inverse3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det.abs() < 1e-15 {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    Some(inv)
}

/// ORB-SLAM's homography score (σ = 1 px): symmetric transfer errors against χ²(2) = 5.991.
fn score_homography(h: &[[f64; 3]; 3], p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 5.991;
    let Some(hi) = inverse3(h) else { return 0.0 };
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (Some(fa), Some(bb)) = (apply_h(h, a), apply_h(&hi, b)) else {
            continue;
        };
        let e2 = (fa.0 - f64::from(b.x)).powi(2) + (fa.1 - f64::from(b.y)).powi(2);
        let e1 = (bb.0 - f64::from(a.x)).powi(2) + (bb.1 - f64::from(a.y)).powi(2);
        if e2 < TH && e1 < TH {
            score += (TH - e2) + (TH - e1);
        }
    }
    score
}

/// ORB-SLAM's fundamental score (σ = 1 px): point-to-epipolar-line errors against χ²(1) = 3.841,
/// scored with the homography's 5.991 so both scores are comparable.
fn score_fundamental(f: &[[f64; 3]; 3], p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 3.841;
    const GAMMA: f64 = 5.991;
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (x1, y1, x2, y2) = (
            f64::from(a.x),
            f64::from(a.y),
            f64::from(b.x),
            f64::from(b.y),
        );
        let l2 = [
            f[0][0] * x1 + f[0][1] * y1 + f[0][2],
            f[1][0] * x1 + f[1][1] * y1 + f[1][2],
            f[2][0] * x1 + f[2][1] * y1 + f[2][2],
        ];
        let l1 = [
            f[0][0] * x2 + f[1][0] * y2 + f[2][0],
            f[0][1] * x2 + f[1][1] * y2 + f[2][1],
            f[0][2] * x2 + f[1][2] * y2 + f[2][2],
        ];
        let n2 = l2[0] * l2[0] + l2[1] * l2[1];
        let n1 = l1[0] * l1[0] + l1[1] * l1[1];
        if n1 < 1e-18 || n2 < 1e-18 {
            continue;
        }
        let e2 = (l2[0] * x2 + l2[1] * y2 + l2[2]).powi(2) / n2;
        let e1 = (l1[0] * x1 + l1[1] * y1 + l1[2]).powi(2) / n1;
        if e2 < TH && e1 < TH {
            score += (GAMMA - e2) + (GAMMA - e1);
        }
    }
    score
}

/// `F = K⁻ᵀ E K⁻¹`.
fn fundamental_from_essential(e: &[[f64; 3]; 3], k: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let ki = inverse3(k).unwrap_or([[0.0; 3]; 3]);
    let mut tmp = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            tmp[i][j] = (0..3).map(|m| e[i][m] * ki[m][j]).sum();
        }
    }
    let mut f = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            f[i][j] = (0..3).map(|m| ki[m][i] * tmp[m][j]).sum();
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearing_is_in_zero_to_two_pi_with_east_zero_and_north_half_pi() {
        assert_eq!(bearing(1.0, 0.0), 0.0);
        assert!((bearing(0.0, 1.0) - PI / 2.0).abs() < 1e-12);
        assert!((bearing(-1.0, 0.0) - PI).abs() < 1e-12);
        assert!((bearing(0.0, -1.0) - 1.5 * PI).abs() < 1e-12);
        assert!((0.0..TAU).contains(&bearing(1.0, -1e-300)));
    }

    #[test]
    fn the_ground_depth_fit_ignores_a_minority_of_raised_points() {
        let mut pts = Vec::new();
        for i in 0..60 {
            let (x, y) = (f64::from(i % 10) - 4.5, f64::from(i / 10) - 3.0);
            pts.push([x, y, 6.0 + 0.05 * x]);
        }
        for i in 0..8 {
            pts.push([f64::from(i) * 0.3, 0.5, 3.0]);
        }
        let z0 = ground_depth_on_axis(&pts).expect("a depth");
        assert!((z0 - 6.0).abs() < 1e-6, "depth {z0}");
    }

    #[test]
    fn option_names_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!("SIFT".parse::<Detector>().expect("sift"), Detector::Sift);
        assert_eq!("flann".parse::<Matcher>().expect("flann"), Matcher::Flann);
        let err = "surf".parse::<Detector>().expect_err("unknown");
        assert!(err.to_string().contains("orb, sift or akaze"));
    }
}
