//! The ground plane under the camera, fitted to triangulated points: its depth on the optical
//! axis turns a unit-baseline reconstruction into metres. Uses no other pipeline module.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};

/// Depth on the optical axis of the ground, from triangulated points (camera-1 frame).
///
/// Up to three planes `z = a + b x + c y` are extracted one after the other by RANSAC (inliers
/// within 5 % of the depth; 300 samples from a fixed-seed generator, so the result is
/// deterministic) and refined by least squares; each must hold at least 20 % of the points.
/// The ground is the **deepest** of them on the optical axis (`a`): raised structures (pillar
/// tops, roofs) are nearer to the camera than the ground around them.
pub(super) fn ground_depth_on_axis(points: &[Vector3<f64>]) -> Option<f64> {
    let n = points.len();
    if n < 5 {
        return None;
    }
    let min_support = (n / 5).max(5);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0x5EED ^ n as u64);
    let mut remaining: Vec<usize> = (0..n).collect();
    let mut best_depth: Option<f64> = None;
    let is_inlier = |c: &Vector3<f64>, p: &Vector3<f64>| {
        (p.z - (c[0] + c[1] * p.x + c[2] * p.y)).abs() < 0.05 * p.z
    };
    for _ in 0..3 {
        if remaining.len() < min_support {
            break;
        }
        let mut best: Option<(Vector3<f64>, usize)> = None;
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
            let sel: Vec<&Vector3<f64>> = remaining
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

/// Least squares `z = a + b x + c y` via the 3x3 normal equations; `None` when they are
/// (nearly) singular, e.g. for collinear points.
fn fit_plane(points: &[&Vector3<f64>]) -> Option<Vector3<f64>> {
    let mut m = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for p in points {
        let row = Vector3::new(1.0, p.x, p.y);
        m += row * row.transpose();
        rhs += row * p.z;
    }
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    m.lu().solve(&rhs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ground_depth_fit_ignores_a_minority_of_raised_points() {
        let mut pts = Vec::new();
        for i in 0..60 {
            let (x, y) = (f64::from(i % 10) - 4.5, f64::from(i / 10) - 3.0);
            pts.push(Vector3::new(x, y, 6.0 + 0.05 * x));
        }
        for i in 0..8 {
            pts.push(Vector3::new(f64::from(i) * 0.3, 0.5, 3.0));
        }
        let z0 = ground_depth_on_axis(&pts).expect("a depth");
        assert!((z0 - 6.0).abs() < 1e-6, "depth {z0}");
    }
}
