//! Solving the two-view geometry of the matched points: under `Auto` both models are fitted
//! and scored to choose one, the chosen model is solved and checked, and the other one is
//! solved when the first is rejected.

use nalgebra::{Matrix3, Rotation2, Vector2};
use opencv::core::{Mat, Point2f, Vector};

use super::error::{Degeneracy, EstimateError, Rejected};
use super::geometry::{
    self, fit_essential, fit_homography, rotation_z, solve_essential, solve_homography,
};
use super::options::{Headings, Model, ModelChoice};
use super::score::{fundamental_from_essential, score_fundamental, score_homography};
use super::{Pipeline, wrap_pi};

/// The fits `Auto` made to choose (`None` for a model fitted only when it is solved).
pub(super) struct Fits {
    pub(super) homography: Option<Option<geometry::Fit>>,
    pub(super) essential: Option<Option<geometry::Fit>>,
}

/// The matched points, as OpenCV vectors and as slices.
#[derive(Clone, Copy)]
pub(super) struct Points<'a> {
    pub(super) v1: &'a Vector<Point2f>,
    pub(super) v2: &'a Vector<Point2f>,
    pub(super) p1: &'a [Point2f],
    pub(super) p2: &'a [Point2f],
}

/// A solved model: the solution and `(dx, dy)` in world axes.
pub(super) type Accepted = (geometry::Solved, f64, f64);

impl Pipeline {
    /// The model to solve first, the score ratio `R_H` (`Auto` only) and the fits made to
    /// choose. `Auto` fits both models to choose; the chosen fit is then used as it is (OpenCV's
    /// RANSAC is seeded per call, so fitting again would give the same model).
    pub(super) fn choose_model(
        &self,
        pts: Points<'_>,
        (k, kk): (&Mat, Matrix3<f64>),
    ) -> Result<(Model, Option<f64>, Fits), EstimateError> {
        let (model, score_ratio, fitted_h, fitted_e) = match self.options.model {
            ModelChoice::Homography => (Model::Homography, None, None, None),
            ModelChoice::Essential => (Model::Essential, None, None, None),
            ModelChoice::Auto => {
                let h = fit_homography(pts.v1, pts.v2, self.options.homography_ransac_px)?;
                let e = fit_essential(pts.v1, pts.v2, k, self.options.essential_ransac_px)?;
                let s_h = h
                    .as_ref()
                    .map_or(0.0, |h| score_homography(&h.matrix, pts.p1, pts.p2));
                let s_f = e.as_ref().map_or(0.0, |e| {
                    score_fundamental(&fundamental_from_essential(&e.matrix, &kk), pts.p1, pts.p2)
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
        let fits = Fits {
            homography: fitted_h,
            essential: fitted_e,
        };
        Ok((model, score_ratio, fits))
    }

    /// Solves `model`, the one the score ratio chose first; under `Auto`, when its solution
    /// fails one of its own checks (too few inliers, degenerate geometry, a rotation
    /// contradicting the headings), the other model, already fitted, is solved before giving
    /// up. Returns the model used, its solution and the first model's rejection, if any.
    pub(super) fn solve_chosen(
        &self,
        model: Model,
        fits: &Fits,
        points: Points<'_>,
        camera_k: (&Mat, Matrix3<f64>),
        altitude: f64,
        headings: Headings,
    ) -> Result<(Model, Accepted, Option<Rejected>), EstimateError> {
        let first = self.solve_model(model, fits, points, camera_k, altitude, headings);
        match first {
            Ok(accepted) => Ok((model, accepted, None)),
            Err(e) => match (self.options.model, Rejected::of(&e)) {
                (ModelChoice::Auto, Some(first)) => {
                    let other = model.other();
                    match self.solve_model(other, fits, points, camera_k, altitude, headings) {
                        Ok(accepted) => {
                            tracing::debug!(first = %first, used = %other, "model fell back");
                            Ok((other, accepted, Some(first)))
                        }
                        Err(e2) => Err(match Rejected::of(&e2) {
                            Some(second) => EstimateError::BothModelsRejected { first, second },
                            None => e2,
                        }),
                    }
                }
                _ => Err(e),
            },
        }
    }

    /// Solves one model from its fit (fitted here unless `Auto` fitted it already) and applies
    /// its checks: enough inliers, a physical decomposition, a rotation agreeing with the
    /// headings, a finite non-zero translation. Returns the solution and `(dx, dy)` in world
    /// axes.
    fn solve_model(
        &self,
        model: Model,
        fits: &Fits,
        pts: Points<'_>,
        (k, kk): (&Mat, Matrix3<f64>),
        altitude: f64,
        headings: Headings,
    ) -> Result<Accepted, EstimateError> {
        let expected_yaw = wrap_pi(headings.cur_rad - headings.pred_rad);
        let known = self
            .options
            .known_rotation
            .then(|| (rotation_z(expected_yaw), kk));
        let no_model = EstimateError::Degenerate {
            model,
            reason: Degeneracy::NoModel,
        };
        let solved = match model {
            Model::Homography => {
                let fitted;
                let h = match &fits.homography {
                    Some(h) => h.as_ref(),
                    None => {
                        fitted = fit_homography(pts.v1, pts.v2, self.options.homography_ransac_px)?;
                        fitted.as_ref()
                    }
                }
                .ok_or(no_model)?;
                self.check_inliers(
                    model,
                    h.inliers.iter().filter(|&&b| b).count(),
                    pts.p1.len(),
                )?;
                solve_homography(h, (pts.p1, pts.p2), k, altitude, expected_yaw, known)?
            }
            Model::Essential => {
                let fitted;
                let e = match &fits.essential {
                    Some(e) => e.as_ref(),
                    None => {
                        fitted =
                            fit_essential(pts.v1, pts.v2, k, self.options.essential_ransac_px)?;
                        fitted.as_ref()
                    }
                }
                .ok_or(no_model)?;
                self.check_inliers(
                    model,
                    e.inliers.iter().filter(|&&b| b).count(),
                    pts.p1.len(),
                )?;
                solve_essential(
                    e,
                    pts.v1,
                    pts.v2,
                    (pts.p1, pts.p2),
                    k,
                    altitude,
                    self.options.min_inliers,
                    known,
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
        // Camera-1 frame: x right, y back, z down. Body: forward = -y, right = x, so the body
        // offset is (forward, left) = (-y, -x), and the predecessor's heading turns it into
        // world axes.
        let body = Vector2::new(-solved.centre.y, -solved.centre.x);
        let world = Rotation2::new(headings.pred_rad) * body;
        let (dx, dy) = (world.x, world.y);
        if !(dx.is_finite() && dy.is_finite() && solved.centre.z.is_finite()) {
            return Err(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NotFinite,
            });
        }
        if dx.hypot(dy) < 1e-6 {
            return Err(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NoTranslation,
            });
        }
        Ok((solved, dx, dy))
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
