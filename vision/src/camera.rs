//! The downward pinhole camera and the drone pose.
//!
//! # Frames
//! - **World**: `x` east, `y` north, `z` up, metres. The ground datum is `z = 0`.
//! - **Body**: forward is `(cos ψ, sin ψ)` in the world plane, where the heading `ψ` is measured
//!   counter-clockwise from east; right is `(sin ψ, -cos ψ)`.
//! - **Camera** (OpenCV's convention): `x` to the right of the image, `y` down the image, `z` along
//!   the optical axis, which points straight down. The top of the image looks forward, so camera
//!   `x` = body right, camera `y` = body backward, camera `z` = world down.
//!
//! A ground point `(X, Y, Z)` seen from pose `(x, y, h, ψ)` lies at depth `h - Z`, and
//! `u = cx + fx · s / (h - Z)`, `v = cy - fy · f / (h - Z)` with `f`, `s` its forward and right
//! offsets from the drone.

use serde::{Deserialize, Serialize};

/// Why a [`Camera`] or a [`Pose`] was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// Width or height is zero or too large for OpenCV (more than 16384 pixels).
    #[error("camera resolution {width}x{height} is invalid: expected 1..=16384 pixels per side")]
    Resolution {
        /// The width asked for, pixels (it, the height or both are out of range).
        width: u32,
        /// The height asked for, pixels.
        height: u32,
    },
    /// The horizontal field of view is not inside (0°, 170°).
    #[error("camera horizontal field of view {hfov_deg}° is invalid: expected a value in (0, 170)")]
    FieldOfView {
        /// The rejected field of view, degrees.
        hfov_deg: f64,
    },
    /// A pose coordinate is not finite, or the altitude is not positive.
    #[error("pose field `{field}` = {value} is invalid: expected {expected}")]
    Pose {
        /// The offending field (`x`, `y`, `altitude`, `heading_rad`).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
}

/// A pinhole camera with square pixels and the principal point at the image centre.
///
/// The intrinsics follow from the resolution and the horizontal field of view:
/// `fx = fy = (width / 2) / tan(hfov / 2)`, `cx = width / 2`, `cy = height / 2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view in degrees.
    pub hfov_deg: f64,
}

impl Default for Camera {
    /// AirSim's default camera: 640×480, 90° horizontal field of view.
    fn default() -> Self {
        Camera {
            width: 640,
            height: 480,
            hfov_deg: 90.0,
        }
    }
}

impl Camera {
    /// A camera, checked by [`Camera::validate`].
    pub fn new(width: u32, height: u32, hfov_deg: f64) -> Result<Camera, CameraError> {
        let camera = Camera {
            width,
            height,
            hfov_deg,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Checks the fields (they are public, so a camera can be built unchecked).
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(CameraError::Resolution {
                width: self.width,
                height: self.height,
            });
        }
        if !(self.hfov_deg.is_finite() && self.hfov_deg > 0.0 && self.hfov_deg < 170.0) {
            return Err(CameraError::FieldOfView {
                hfov_deg: self.hfov_deg,
            });
        }
        Ok(())
    }

    /// Focal length in pixels (`fx = fy`).
    pub fn focal_px(&self) -> f64 {
        (f64::from(self.width) / 2.0) / (self.hfov_deg.to_radians() / 2.0).tan()
    }

    /// Principal point `(cx, cy)` in pixels.
    pub fn principal_point(&self) -> (f64, f64) {
        (f64::from(self.width) / 2.0, f64::from(self.height) / 2.0)
    }

    /// The intrinsic matrix `K`, row-major.
    pub fn intrinsics(&self) -> [[f64; 3]; 3] {
        let f = self.focal_px();
        let (cx, cy) = self.principal_point();
        [[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]]
    }

    /// Number of bytes of one RGB8 frame: `width · height · 3`.
    pub fn rgb_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Ground sample distance at the image centre (metres per pixel) at `depth` metres.
    pub fn ground_sample_distance(&self, depth: f64) -> f64 {
        depth / self.focal_px()
    }

    /// Projects the world point `(wx, wy, wz)` into the image of a camera at `pose`.
    /// Returns `None` for points at or above the camera. The pixel may lie outside the image.
    pub fn project(&self, pose: &Pose, wx: f64, wy: f64, wz: f64) -> Option<(f64, f64)> {
        let depth = pose.altitude - wz;
        if depth <= 1e-9 {
            return None;
        }
        let (fwd, right) = pose.body_axes();
        let (ex, ey) = (wx - pose.x, wy - pose.y);
        let f = ex * fwd.0 + ey * fwd.1;
        let s = ex * right.0 + ey * right.1;
        let fp = self.focal_px();
        let (cx, cy) = self.principal_point();
        Some((cx + fp * s / depth, cy - fp * f / depth))
    }

    /// The horizontal offset (world axes) per metre of descent of the ray through pixel
    /// `(u, v)`: the ray meets height `z` at `(pose.x, pose.y) + (altitude - z) · offset`.
    pub fn ray_offset(&self, pose: &Pose, u: f64, v: f64) -> (f64, f64) {
        let fp = self.focal_px();
        let (cx, cy) = self.principal_point();
        let s = (u - cx) / fp;
        let f = -(v - cy) / fp;
        let (fwd, right) = pose.body_axes();
        (f * fwd.0 + s * right.0, f * fwd.1 + s * right.1)
    }
}

/// A drone's pose: position in the world plane, altitude above the datum, heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Height of the camera above the ground datum `z = 0`, metres.
    pub altitude: f64,
    /// Heading, radians, counter-clockwise from east (0 = facing east, π/2 = facing north).
    pub heading_rad: f64,
}

impl Pose {
    /// A pose; see [`Pose::validate`].
    pub fn new(x: f64, y: f64, altitude: f64, heading_rad: f64) -> Pose {
        Pose {
            x,
            y,
            altitude,
            heading_rad,
        }
    }

    /// Checks that every field is finite and the altitude positive.
    pub fn validate(&self) -> Result<(), CameraError> {
        for (field, value) in [
            ("x", self.x),
            ("y", self.y),
            ("heading_rad", self.heading_rad),
        ] {
            if !value.is_finite() {
                return Err(CameraError::Pose {
                    field,
                    value,
                    expected: "a finite number",
                });
            }
        }
        if !(self.altitude.is_finite() && self.altitude > 0.0) {
            return Err(CameraError::Pose {
                field: "altitude",
                value: self.altitude,
                expected: "a finite number of metres above 0",
            });
        }
        Ok(())
    }

    /// The body's forward and right unit vectors in world axes.
    pub fn body_axes(&self) -> ((f64, f64), (f64, f64)) {
        let (s, c) = self.heading_rad.sin_cos();
        ((c, s), (s, -c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_camera_has_airsim_intrinsics() {
        let k = Camera::default().intrinsics();
        assert!((k[0][0] - 320.0).abs() < 1e-9);
        assert!((k[1][1] - 320.0).abs() < 1e-9);
        assert_eq!((k[0][2], k[1][2]), (320.0, 240.0));
    }

    #[test]
    fn a_point_ahead_appears_above_the_centre_and_a_point_to_the_right_to_the_right() {
        let cam = Camera::default();
        for heading in [0.0, 0.7, 2.0, -2.5] {
            let pose = Pose::new(3.0, -4.0, 10.0, heading);
            let (fwd, right) = pose.body_axes();
            let (u, v) = cam
                .project(&pose, 3.0 + fwd.0, -4.0 + fwd.1, 0.0)
                .expect("in front");
            assert!(
                (u - 320.0).abs() < 1e-9 && v < 240.0,
                "forward point at ({u}, {v})"
            );
            let (u, v) = cam
                .project(&pose, 3.0 + right.0, -4.0 + right.1, 0.0)
                .expect("in front");
            assert!(
                u > 320.0 && (v - 240.0).abs() < 1e-9,
                "right point at ({u}, {v})"
            );
        }
    }

    #[test]
    fn ray_offset_inverts_projection() {
        let cam = Camera::default();
        let pose = Pose::new(1.0, 2.0, 12.0, 0.4);
        let (ox, oy) = cam.ray_offset(&pose, 100.0, 400.0);
        let (gx, gy) = (pose.x + 12.0 * ox, pose.y + 12.0 * oy);
        let (u, v) = cam.project(&pose, gx, gy, 0.0).expect("in front");
        assert!((u - 100.0).abs() < 1e-9 && (v - 400.0).abs() < 1e-9);
    }

    #[test]
    fn invalid_cameras_and_poses_are_rejected_with_the_field_named() {
        assert!(matches!(
            Camera::new(0, 480, 90.0),
            Err(CameraError::Resolution { .. })
        ));
        assert!(matches!(
            Camera::new(640, 480, 180.0),
            Err(CameraError::FieldOfView { .. })
        ));
        let err = Pose::new(0.0, 0.0, -1.0, 0.0)
            .validate()
            .expect_err("negative altitude");
        assert!(err.to_string().contains("altitude"));
        let err = Pose::new(f64::NAN, 0.0, 1.0, 0.0)
            .validate()
            .expect_err("NaN x");
        assert!(err.to_string().contains("`x`"));
    }
}
