//! What a caller chooses and gives: the detector, matcher and model options, and the two
//! drones' headings. The bottom layer of the pipeline: it uses no other pipeline module.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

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

    /// Whether its descriptors are binary strings (matched by Hamming distance).
    pub(super) fn binary(self) -> bool {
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
    /// Essential matrix, scaled by the ground plane fitted to the triangulated points.
    Essential,
}

impl Model {
    /// The other model (the one `Auto` falls back to).
    pub fn other(self) -> Model {
        match self {
            Model::Homography => Model::Essential,
            Model::Essential => Model::Homography,
        }
    }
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
    /// The option's name (`detector`, `matcher`, `model`).
    pub option: &'static str,
    /// The string that was not recognised.
    pub given: String,
    /// The accepted names, as a person reads them.
    pub expected: &'static str,
}

/// Settings of the pipeline. `PipelineOptions::default()` is ORB, brute force, automatic model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineOptions {
    /// Finds the keypoints and describes them.
    pub detector: Detector,
    /// Pairs the descriptors of the two frames.
    pub matcher: Matcher,
    /// The two-view model fitted to the matches, or `Auto` to choose per pair.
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
    /// De-rotate the matched points of each frame by its camera's known attitude (the IMU's
    /// roll and pitch, [`Pipeline::estimate_with_attitudes`](super::Pipeline::estimate_with_attitudes))
    /// before fitting the geometry; off: the cameras are taken as level.
    pub use_attitude: bool,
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
            use_attitude: false,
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
    /// The predecessor's heading: it turns the estimate into world axes.
    pub pred_rad: f64,
    /// The current drone's heading: with `pred_rad`, the relative yaw the estimated rotation
    /// is checked against.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn option_names_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!("SIFT".parse::<Detector>().expect("sift"), Detector::Sift);
        assert_eq!("flann".parse::<Matcher>().expect("flann"), Matcher::Flann);
        let err = "surf".parse::<Detector>().expect_err("unknown");
        assert!(err.to_string().contains("orb, sift or akaze"));
    }
}
