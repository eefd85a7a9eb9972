//! Why an estimate failed. Uses only [`super::options`] (the model and detector named in
//! the errors).

use std::fmt;

use serde::{Deserialize, Serialize};

use super::options::{Detector, Model};

/// Which of the two frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The frame of the drone ahead, the reference of the estimate.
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

/// Why a model's solution was rejected: the model-specific failures after which `Auto` tries
/// the other model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "check")]
pub enum Rejection {
    /// Too few matches are inliers of the model.
    TooFewInliers {
        /// Matches consistent with the model.
        found: usize,
        /// Matches the model was fitted to.
        matches: usize,
        /// Fewest inliers accepted.
        needed: usize,
    },
    /// The model's geometry gave no usable solution.
    Degenerate(Degeneracy),
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::TooFewInliers {
                found,
                matches,
                needed,
            } => write!(
                f,
                "too few inliers: {found} of {matches} matches, {needed} needed"
            ),
            Rejection::Degenerate(reason) => write!(f, "degenerate geometry: {reason}"),
        }
    }
}

/// A model that was solved and rejected, and why.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// The model that was rejected.
    pub model: Model,
    /// The check it failed.
    #[serde(flatten)]
    pub reason: Rejection,
}

impl fmt::Display for Rejected {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} rejected ({})", self.model, self.reason)
    }
}

impl Rejected {
    /// The rejection an error stands for, when it is one of a model's own checks (too few
    /// inliers, degenerate geometry); `None` for every other error (bad input, OpenCV, ...).
    pub fn of(e: &EstimateError) -> Option<Rejected> {
        match *e {
            EstimateError::TooFewInliers {
                model,
                found,
                matches,
                needed,
            } => Some(Rejected {
                model,
                reason: Rejection::TooFewInliers {
                    found,
                    matches,
                    needed,
                },
            }),
            EstimateError::Degenerate { model, reason } => Some(Rejected {
                model,
                reason: Rejection::Degenerate(reason),
            }),
            _ => None,
        }
    }
}

/// Why `estimate_relative` gave no estimate. Never a NaN, never a silent zero.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// A frame's size differs from the camera's resolution.
    #[error("{frame} frame is {width}x{height}, the camera is {expected_width}x{expected_height}")]
    FrameSize {
        /// The frame whose size is wrong.
        frame: Frame,
        /// The frame's width, pixels.
        width: u32,
        /// The frame's height, pixels.
        height: u32,
        /// The width the camera renders, pixels.
        expected_width: u32,
        /// The height the camera renders, pixels.
        expected_height: u32,
    },
    /// A numeric input is invalid.
    #[error("{what} = {value} is invalid: expected {expected}")]
    InvalidInput {
        /// The input's name as a person reads it (`altitude`, `ratio`, ...).
        what: &'static str,
        /// The rejected value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Too few features in a frame.
    #[error("too few features in the {frame} frame: {found} found, {needed} needed")]
    TooFewFeatures {
        /// The frame short of features.
        frame: Frame,
        /// Keypoints the detector found in it.
        found: usize,
        /// Fewest keypoints accepted (`min_features`, at least 2).
        needed: usize,
    },
    /// Too few matches survive the ratio test.
    #[error("too few matches: {found} after the ratio test, {needed} needed")]
    TooFewMatches {
        /// Matches that passed Lowe's ratio test.
        found: usize,
        /// Fewest matches accepted (`min_matches`, at least 8).
        needed: usize,
    },
    /// Too few inliers of the chosen model.
    #[error("too few {model} inliers: {found} of {matches} matches, {needed} needed")]
    TooFewInliers {
        /// The model whose inliers were counted.
        model: Model,
        /// Matches consistent with the model.
        found: usize,
        /// Matches the model was fitted to.
        matches: usize,
        /// Fewest inliers accepted (`min_inliers`, at least 5).
        needed: usize,
    },
    /// The matches admit no usable solution of the model (see [`Degeneracy`]).
    #[error("degenerate {model} geometry: {reason}")]
    Degenerate {
        /// The model that was being solved.
        model: Model,
        /// What made its geometry unusable.
        reason: Degeneracy,
    },
    /// `Auto`: the model chosen by the score ratio was rejected, and so was the other one.
    #[error("no model gave an estimate: {first}, then {second}")]
    BothModelsRejected {
        /// The model chosen first, and why it was rejected.
        first: Rejected,
        /// The other model, tried next, and why it was rejected too.
        second: Rejected,
    },
    /// Features given to [`super::Pipeline::estimate_with`] come from another detector.
    #[error("the {frame} frame's features come from {features}, this pipeline uses {pipeline}")]
    FeaturesMismatch {
        /// The frame whose features are foreign.
        frame: Frame,
        /// The detector that found the features given for that frame.
        features: Detector,
        /// The detector this pipeline was built with.
        pipeline: Detector,
    },
    /// `subpixel` is on, but a frame's features carry no grey levels to refine in (they were
    /// decoded from a packet, which holds keypoints and descriptors, not the frame).
    #[error(
        "the {frame} frame's features carry no pixels (decoded from a feature packet), and sub-pixel refinement needs them: turn `subpixel` off for features sent between hosts"
    )]
    NoPixels {
        /// The frame without pixels.
        frame: Frame,
    },
    /// An OpenCV call failed.
    #[error("OpenCV failed while {stage}")]
    OpenCv {
        /// What was being done, e.g. `fitting the homography`.
        stage: &'static str,
        /// OpenCV's error, with its code and message.
        #[source]
        source: opencv::Error,
    },
}

/// Maps an OpenCV error to [`EstimateError::OpenCv`] naming the stage that failed.
pub(super) fn cv(stage: &'static str) -> impl FnOnce(opencv::Error) -> EstimateError {
    move |source| EstimateError::OpenCv { stage, source }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rejection_serialises_as_its_model_check_and_reason_and_reads_back() {
        let r = Rejected {
            model: Model::Essential,
            reason: Rejection::Degenerate(Degeneracy::RotationDisagrees {
                estimated_rad: 0.25,
                expected_rad: 0.5,
            }),
        };
        let json = serde_json::to_value(r).expect("serialise");
        assert_eq!(
            json,
            serde_json::json!({"model": "essential", "check": "degenerate",
                "reason": "rotation_disagrees", "estimated_rad": 0.25, "expected_rad": 0.5})
        );
        assert_eq!(serde_json::from_value::<Rejected>(json).expect("read"), r);
        let few = Rejected {
            model: Model::Homography,
            reason: Rejection::TooFewInliers {
                found: 3,
                matches: 40,
                needed: 8,
            },
        };
        let json = serde_json::to_string(&few).expect("serialise");
        assert_eq!(
            json,
            r#"{"model":"homography","check":"too_few_inliers","found":3,"matches":40,"needed":8}"#
        );
        assert_eq!(serde_json::from_str::<Rejected>(&json).expect("read"), few);
    }

    #[test]
    fn only_a_model_s_own_checks_count_as_its_rejection() {
        let e = EstimateError::TooFewMatches {
            found: 3,
            needed: 8,
        };
        assert_eq!(Rejected::of(&e), None);
        let e = EstimateError::Degenerate {
            model: Model::Homography,
            reason: Degeneracy::NoPhysicalSolution,
        };
        assert_eq!(
            Rejected::of(&e).map(|r| r.model),
            Some(Model::Homography),
            "{e}"
        );
    }
}
