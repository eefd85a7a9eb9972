//! The camera's tilt: the roll and pitch of a drone whose camera is fixed to its body (no
//! gimbal), and the rotation that turns a level camera's rays into the tilted camera's.
//!
//! # Convention
//! The body axes are forward, right, down (aerospace FRD). **Roll** `φ` turns about the forward
//! axis, positive right side down; **pitch** `θ` turns about the right axis, positive nose up.
//! The tilt is `R = R_y(θ) · R_x(φ)` (the yaw-pitch-roll sequence without the yaw, which the
//! heading of [`Pose`](crate::Pose) already carries): a vector in body axes becomes `R ·` it in
//! the level body axes. Nose up turns the downward camera to look ahead: the ground point at
//! the image centre moves `altitude · tan θ` forward; right side down makes it look left (the
//! centre moves `altitude · tan φ` to the left).
//!
//! The camera's own axes (OpenCV: x right in the image, y down, z along the optical axis) are
//! body right, body backward and body down ([`crate::camera`]), so in camera coordinates the
//! tilt is `Cᵀ R C` with `C` the camera-to-body permutation. A pixel `p` of the tilted camera
//! sees the ray `K⁻¹ p`; the level camera sees it at `K Cᵀ R C K⁻¹ p`: the pure-rotation
//! homography that [`Attitude::level_homography`] returns and the pipeline's de-rotation uses.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;

/// The largest tilt accepted per axis, degrees: beyond it the corners of a 90° camera look at
/// the horizon and the frame would be mostly sky.
pub const MAX_TILT_DEG: f64 = 30.0;

/// A camera tilt (roll and pitch, radians). `Attitude::LEVEL` is the downward camera of every
/// frame before tilts existed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Attitude {
    /// Roll about the forward axis, radians, positive right side down.
    pub roll_rad: f64,
    /// Pitch about the right axis, radians, positive nose up.
    pub pitch_rad: f64,
}

/// Why an [`Attitude`] was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "attitude `{field}` = {value_deg}° is invalid: expected a finite angle within ±{MAX_TILT_DEG}°"
)]
pub struct AttitudeError {
    /// `roll` or `pitch`.
    pub field: &'static str,
    /// The rejected angle, degrees.
    pub value_deg: f64,
}

/// Camera axes in body (forward, right, down) axes: the columns are camera x (body right),
/// camera y (body backward) and camera z (body down).
fn camera_to_body() -> Matrix3<f64> {
    Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
}

impl Attitude {
    /// The level camera.
    pub const LEVEL: Attitude = Attitude {
        roll_rad: 0.0,
        pitch_rad: 0.0,
    };

    /// An attitude from degrees.
    pub fn from_degrees(roll_deg: f64, pitch_deg: f64) -> Attitude {
        Attitude {
            roll_rad: roll_deg.to_radians(),
            pitch_rad: pitch_deg.to_radians(),
        }
    }

    /// Whether both angles are exactly zero (then rendering takes the level camera's path and
    /// its pixels are those of a frame without any attitude).
    pub fn is_level(&self) -> bool {
        self.roll_rad == 0.0 && self.pitch_rad == 0.0
    }

    /// Checks that both angles are finite and within ±[`MAX_TILT_DEG`].
    pub fn validate(&self) -> Result<(), AttitudeError> {
        for (field, value) in [("roll", self.roll_rad), ("pitch", self.pitch_rad)] {
            if !(value.is_finite() && value.to_degrees().abs() <= MAX_TILT_DEG) {
                return Err(AttitudeError {
                    field,
                    value_deg: value.to_degrees(),
                });
            }
        }
        Ok(())
    }

    /// A random tilt: roll and pitch independent, normal with standard deviation `sigma_deg`
    /// (Box-Muller on two uniform draws of `rng`), each clamped to ±[`MAX_TILT_DEG`]. A zero
    /// `sigma_deg` returns [`Attitude::LEVEL`] without drawing anything.
    pub fn gaussian(sigma_deg: f64, rng: &mut impl rand::Rng) -> Attitude {
        if sigma_deg == 0.0 {
            return Attitude::LEVEL;
        }
        let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln u1 is finite
        let u2: f64 = rng.random();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        let rho = (-2.0 * u1.ln()).sqrt() * sigma_deg;
        let clamp = |x: f64| x.clamp(-MAX_TILT_DEG, MAX_TILT_DEG);
        Attitude::from_degrees(clamp(rho * c), clamp(rho * s))
    }

    /// The attitude of a drone whose thrust axis is tilted by `tilt` (world axes, the tangent
    /// of the tilt along world `x` and `y`: a quadrotor accelerating along `tilt`), heading
    /// `heading_rad`, camera fixed to the body: its optical axis then meets the ground
    /// `altitude · |tilt|` *behind* the tilt, at `−altitude · tilt` from the point below. Each
    /// angle is clamped to ±[`MAX_TILT_DEG`].
    pub fn from_thrust_tilt(tilt: (f64, f64), heading_rad: f64) -> Attitude {
        let (s, c) = heading_rad.sin_cos();
        let (fwd, right) = ((c, s), (s, -c));
        let o = (-tilt.0, -tilt.1);
        let f_off = o.0 * fwd.0 + o.1 * fwd.1;
        let r_off = o.0 * right.0 + o.1 * right.1;
        let max = MAX_TILT_DEG.to_radians();
        let pitch = f_off.atan().clamp(-max, max);
        let roll = (-r_off * pitch.cos()).atan().clamp(-max, max);
        Attitude {
            roll_rad: roll,
            pitch_rad: pitch,
        }
    }

    /// The tilt `R = R_y(pitch) · R_x(roll)` in body (forward, right, down) axes.
    pub fn body_rotation(&self) -> Rotation3<f64> {
        Rotation3::from_euler_angles(self.roll_rad, self.pitch_rad, 0.0)
    }

    /// The tilt in camera axes, `Cᵀ R C`: a ray `d` of the tilted camera (camera coordinates)
    /// is the ray `Cᵀ R C d` of a level camera at the same place and heading.
    pub fn camera_rotation(&self) -> Matrix3<f64> {
        let c = camera_to_body();
        c.transpose() * self.body_rotation().matrix() * c
    }

    /// The pure-rotation homography `K Cᵀ R C K⁻¹` from the tilted camera's pixels to those
    /// of the level camera at the same place and heading.
    pub fn level_homography(&self, camera: &Camera) -> Matrix3<f64> {
        let k = Matrix3::from_row_slice(camera.intrinsics().as_flattened());
        let f = camera.focal_px();
        let (cx, cy) = camera.principal_point();
        let k_inv = Matrix3::new(1.0 / f, 0.0, -cx / f, 0.0, 1.0 / f, -cy / f, 0.0, 0.0, 1.0);
        k * self.camera_rotation() * k_inv
    }

    /// The level camera's normalised ray `(s, f)` (right and forward offset per metre of
    /// descent, see [`crate::camera`]) of the tilted camera's normalised image point
    /// `(xn, yn) = ((u - cx) / focal, (v - cy) / focal)`; `None` when the ray does not point
    /// down.
    pub fn level_ray(rotation: &Matrix3<f64>, xn: f64, yn: f64) -> Option<(f64, f64)> {
        let d = rotation * Vector3::new(xn, yn, 1.0);
        (d.z > 1e-9).then(|| (d.x / d.z, -d.y / d.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thrust_tilt_points_the_camera_at_the_ground_behind_the_tilt() {
        for (tilt, heading) in [
            ((0.1, 0.0), 0.0),
            ((0.0, -0.2), 0.0),
            ((0.15, 0.25), 0.0),
            ((0.15, 0.25), 0.9),
        ] {
            let a = Attitude::from_thrust_tilt(tilt, heading);
            let (s, f) = Attitude::level_ray(&a.camera_rotation(), 0.0, 0.0).expect("down");
            // (s, f) is the centre's right and forward offset per metre of descent, body axes.
            let (sh, ch) = f64::sin_cos(heading);
            let world = (f * ch + s * sh, f * sh - s * ch);
            assert!(
                (world.0 + tilt.0).abs() < 1e-12 && (world.1 + tilt.1).abs() < 1e-12,
                "{tilt:?} {heading}: {world:?}"
            );
        }
        let steep = Attitude::from_thrust_tilt((2.0, 0.0), 0.0);
        assert!((steep.pitch_rad.to_degrees() + MAX_TILT_DEG).abs() < 1e-9);
    }

    #[test]
    fn nose_up_looks_ahead_and_right_side_down_looks_left_by_the_tangent() {
        for k in [1.0f64, 2.0, 5.0, 20.0] {
            let t = k.to_radians().tan();
            let pitch = Attitude::from_degrees(0.0, k).camera_rotation();
            let (s, f) = Attitude::level_ray(&pitch, 0.0, 0.0).expect("down");
            assert!(
                s.abs() < 1e-12 && (f - t).abs() < 1e-12,
                "pitch {k}: ({s}, {f})"
            );
            let roll = Attitude::from_degrees(k, 0.0).camera_rotation();
            let (s, f) = Attitude::level_ray(&roll, 0.0, 0.0).expect("down");
            assert!(
                (s + t).abs() < 1e-12 && f.abs() < 1e-12,
                "roll {k}: ({s}, {f})"
            );
        }
    }

    #[test]
    fn gaussian_tilts_have_the_asked_spread_and_zero_spread_draws_nothing() {
        use rand::SeedableRng;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 20_000;
        let (mut sr, mut sp) = (0.0, 0.0);
        for _ in 0..n {
            let a = Attitude::gaussian(2.0, &mut rng);
            sr += a.roll_rad.to_degrees().powi(2);
            sp += a.pitch_rad.to_degrees().powi(2);
        }
        let (sr, sp) = ((sr / n as f64).sqrt(), (sp / n as f64).sqrt());
        assert!(
            (sr - 2.0).abs() < 0.05 && (sp - 2.0).abs() < 0.05,
            "{sr} {sp}"
        );
        let mut a = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
        let b = a.clone();
        assert_eq!(Attitude::gaussian(0.0, &mut a), Attitude::LEVEL);
        assert_eq!(a, b, "a zero spread must not advance the generator");
    }

    #[test]
    fn the_level_homography_of_the_level_camera_is_the_identity() {
        let h = Attitude::LEVEL.level_homography(&Camera::default());
        assert!((h - Matrix3::identity()).norm() < 1e-12, "{h}");
    }

    #[test]
    fn tilts_beyond_the_limit_or_not_finite_are_rejected_naming_the_axis() {
        let e = Attitude::from_degrees(0.0, 31.0)
            .validate()
            .expect_err("too steep");
        assert!(e.to_string().contains("`pitch` = 31"), "{e}");
        let e = Attitude {
            roll_rad: f64::NAN,
            pitch_rad: 0.0,
        }
        .validate()
        .expect_err("NaN");
        assert!(e.to_string().contains("`roll`"), "{e}");
        assert!(Attitude::from_degrees(-30.0, 30.0).validate().is_ok());
    }
}
