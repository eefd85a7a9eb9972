//! ORB-SLAM's model scores, which `ModelChoice::Auto` compares to choose between the
//! homography and the essential matrix. Uses no other pipeline module.

use nalgebra::{Matrix3, Vector2, Vector3};
use opencv::core::Point2f;

/// A pixel in homogeneous coordinates.
fn homogeneous(p: Point2f) -> Vector3<f64> {
    Vector3::new(f64::from(p.x), f64::from(p.y), 1.0)
}

/// The pixel `h` maps `p` to, or `None` when it maps it (nearly) to infinity.
fn apply_h(h: &Matrix3<f64>, p: Point2f) -> Option<Vector2<f64>> {
    let q = h * homogeneous(p);
    (q.z.abs() >= 1e-12).then(|| q.xy() / q.z)
}

/// ORB-SLAM's homography score (σ = 1 px): symmetric transfer errors against χ²(2) = 5.991.
pub(super) fn score_homography(h: &Matrix3<f64>, p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 5.991;
    if h.determinant().abs() < 1e-15 {
        return 0.0;
    }
    let Some(hi) = h.try_inverse() else {
        return 0.0;
    };
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (Some(fa), Some(bb)) = (apply_h(h, a), apply_h(&hi, b)) else {
            continue;
        };
        let e2 = (fa - homogeneous(b).xy()).norm_squared();
        let e1 = (bb - homogeneous(a).xy()).norm_squared();
        if e2 < TH && e1 < TH {
            score += (TH - e2) + (TH - e1);
        }
    }
    score
}

/// ORB-SLAM's fundamental score (σ = 1 px): point-to-epipolar-line errors against χ²(1) = 3.841,
/// scored with the homography's 5.991 so both scores are comparable.
pub(super) fn score_fundamental(f: &Matrix3<f64>, p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 3.841;
    const GAMMA: f64 = 5.991;
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (x1, x2) = (homogeneous(a), homogeneous(b));
        // The epipolar lines of x1 in the second image and of x2 in the first.
        let (l2, l1) = (f * x1, f.tr_mul(&x2));
        let n2 = l2.xy().norm_squared();
        let n1 = l1.xy().norm_squared();
        if n1 < 1e-18 || n2 < 1e-18 {
            continue;
        }
        let e2 = l2.dot(&x2).powi(2) / n2;
        let e1 = l1.dot(&x1).powi(2) / n1;
        if e2 < TH && e1 < TH {
            score += (GAMMA - e2) + (GAMMA - e1);
        }
    }
    score
}

/// `F = K⁻ᵀ E K⁻¹` (zero when `K` is singular, which scores nothing).
pub(super) fn fundamental_from_essential(e: &Matrix3<f64>, k: &Matrix3<f64>) -> Matrix3<f64> {
    let ki = k.try_inverse().unwrap_or_else(Matrix3::zeros);
    ki.transpose() * (e * ki)
}
