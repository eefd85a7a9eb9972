//! Two-view geometry: fitting the homography and the essential matrix with OpenCV, choosing
//! and scaling their decompositions, refining the translation when the rotation is known, and
//! the ground-plane fit that gives the metric scale. Uses [`super::options`] and
//! [`super::error`] only.

use controller::wrap_pm_pi;
use opencv::calib3d;
use opencv::core::{self, Mat, Point2f, Vector};
use opencv::prelude::*;

use super::error::{Degeneracy, EstimateError, cv};
use super::options::Model;

/// The headings' camera rotation and the intrinsics, when the rotation is taken as known.
pub(super) type KnownRotation = Option<([[f64; 3]; 3], [[f64; 3]; 3])>;

/// A fitted model with its RANSAC inlier mask.
pub(super) struct Fit {
    pub(super) matrix: [[f64; 3]; 3],
    mat: Mat,
    pub(super) inliers: Vec<bool>,
}

/// The solved pose: camera-2 centre in camera-1 coordinates (metres), relative yaw, inliers.
pub(super) struct Solved {
    pub(super) centre: [f64; 3],
    pub(super) yaw: f64,
    pub(super) matrix: [[f64; 3]; 3],
    pub(super) inliers: Vec<bool>,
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

pub(super) fn fit_homography(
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

pub(super) fn fit_essential(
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

pub(super) fn solve_homography(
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
        let cost = (1.0 - n[2]) + 0.1 * wrap_pm_pi(yaw - expected_yaw).abs();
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

pub(super) fn solve_essential(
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
pub(super) fn rotation_z(yaw: f64) -> [[f64; 3]; 3] {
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
fn ground_depth_on_axis(points: &[[f64; 3]]) -> Option<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
