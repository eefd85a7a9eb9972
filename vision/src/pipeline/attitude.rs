//! De-rotation by known attitude: when the drones' IMUs report each frame's camera roll and
//! pitch ([`Attitude`]), the matched points of each frame are moved by the pure-rotation
//! homography `K Cᵀ R C K⁻¹` ([`Attitude::level_homography`]) to where a level camera at the
//! same place would have seen them, and the two-view geometry then solves for level cameras as
//! it always does. Uses only [`super::options`]' types (none of the pipeline's own state).

use nalgebra::{Matrix3, Vector3};
use opencv::core::Point2f;
use serde::{Deserialize, Serialize};

use crate::attitude::Attitude;
use crate::camera::Camera;

/// The camera attitudes of the two frames of an estimate, from the drones' IMUs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Attitudes {
    /// The predecessor's camera when its frame was taken.
    pub pred: Attitude,
    /// The current drone's camera when its frame was taken.
    pub cur: Attitude,
}

impl Attitudes {
    /// Both cameras level (what the pipeline assumes without attitudes).
    pub const LEVEL: Attitudes = Attitudes {
        pred: Attitude::LEVEL,
        cur: Attitude::LEVEL,
    };
}

/// Moves `points` (pixels of a frame taken with `attitude`) to the level camera's pixels.
/// A level attitude leaves them exactly as they are.
pub(super) fn derotate(points: &mut [Point2f], camera: &Camera, attitude: &Attitude) {
    if attitude.is_level() {
        return;
    }
    let h: Matrix3<f64> = attitude.level_homography(camera);
    for p in points {
        let q = h * Vector3::new(f64::from(p.x), f64::from(p.y), 1.0);
        // Rays of a frame the renderer accepts point down: q.z > 0.
        if q.z > 1e-9 {
            *p = Point2f::new((q.x / q.z) as f32, (q.y / q.z) as f32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derotating_the_centre_of_a_pitched_frame_puts_it_where_the_level_camera_sees_it() {
        let camera = Camera::default();
        let mut pts = [Point2f::new(320.0, 240.0)];
        derotate(&mut pts, &camera, &Attitude::from_degrees(0.0, 5.0));
        // Nose up 5°: the centre's ground point lies altitude · tan 5° ahead, which the level
        // camera sees focal · tan 5° above its centre.
        let want = 240.0 - 320.0 * 5f64.to_radians().tan();
        assert!((pts[0].x - 320.0).abs() < 1e-3, "{:?}", pts[0]);
        assert!(
            (f64::from(pts[0].y) - want).abs() < 1e-3,
            "{:?} vs {want}",
            pts[0]
        );
    }
}
