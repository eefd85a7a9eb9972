//! Two-view geometry: fitting the homography and the essential matrix with OpenCV, choosing
//! and scaling their decompositions, and re-estimating the translation when the rotation is
//! known from the headings. OpenCV's matrices become `nalgebra` ones here, once, as they are
//! read. Uses [`super::options`], [`super::error`] and [`super::plane`].

use nalgebra::{Matrix3, Rotation2, Rotation3, SymmetricEigen, Vector3};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2f, Vector};
use opencv::prelude::*;

use super::error::{Degeneracy, EstimateError, cv};
use super::options::Model;
use super::plane::ground_depth_on_axis;

/// The headings' camera rotation and the intrinsics, when the rotation is taken as known.
pub(super) type KnownRotation = Option<(Rotation3<f64>, Matrix3<f64>)>;

/// A fitted model with its RANSAC inlier mask.
pub(super) struct Fit {
    pub(super) matrix: Matrix3<f64>,
    /// The same matrix as OpenCV returned it, for the decomposition.
    mat: Mat,
    pub(super) inliers: Vec<bool>,
}

/// The solved pose: camera-2 centre in camera-1 coordinates (metres), relative yaw, inliers.
pub(super) struct Solved {
    pub(super) centre: Vector3<f64>,
    pub(super) yaw: f64,
    pub(super) matrix: Matrix3<f64>,
    pub(super) inliers: Vec<bool>,
}

/// A 3×3 `CV_64F` matrix of OpenCV as an `nalgebra` matrix.
fn matrix3(m: &Mat) -> Result<Matrix3<f64>, opencv::Error> {
    let mut out = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            out[(r, c)] = *m.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    Ok(out)
}

/// A 3-vector of OpenCV (`CV_64F`, a row or a column) as an `nalgebra` vector.
fn vector3(m: &Mat) -> Result<Vector3<f64>, opencv::Error> {
    let mut out = Vector3::zeros();
    for i in 0..m.total().min(3) {
        out[i] = if m.rows() >= 3 {
            *m.at_2d::<f64>(i as i32, 0)?
        } else {
            *m.at_2d::<f64>(0, i as i32)?
        };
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

/// The yaw of a camera rotation (the angle of its first column in the image plane).
fn yaw_of(r: &Matrix3<f64>) -> f64 {
    r[(1, 0)].atan2(r[(0, 0)])
}

/// `-Rᵀ t`: the second camera's centre in the first camera's frame, for `X₂ = R X₁ + t`.
fn centre(r: &Matrix3<f64>, t: &Vector3<f64>) -> Vector3<f64> {
    -r.tr_mul(t)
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
    let matrix = matrix3(&h).map_err(cv("reading the homography"))?;
    if matrix.iter().any(|v| !v.is_finite()) {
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
    let matrix = matrix3(&e3).map_err(cv("reading the essential matrix"))?;
    if matrix.iter().any(|v| !v.is_finite()) {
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
    (p1, p2): (&[Point2f], &[Point2f]),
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
    let mut best: Option<(f64, Vector3<f64>, Solved)> = None;
    for i in 0..rs.len() {
        let r = matrix3(&rs.get(i).map_err(cv("reading rotations"))?)
            .map_err(cv("reading rotations"))?;
        let t = vector3(&ts.get(i).map_err(cv("reading translations"))?)
            .map_err(cv("reading translations"))?;
        let n =
            vector3(&ns.get(i).map_err(cv("reading normals"))?).map_err(cv("reading normals"))?;
        if n.z <= 0.5 {
            continue;
        }
        let yaw = yaw_of(&r);
        let cost = (1.0 - n.z) + 0.1 * controller::wrap_pm_pi(yaw - expected_yaw).abs();
        // The plane is at depth `altitude` along its normal: `d = altitude · n_z`.
        let d = altitude * n.z;
        if best.as_ref().is_none_or(|(c, _, _)| cost < *c) {
            best = Some((
                cost,
                t,
                Solved {
                    centre: centre(&r, &(t * d)),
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
        solved.centre = centre(r_imu.matrix(), &(t_ref * (altitude / z0)));
    }
    Ok(solved)
}

#[allow(clippy::too_many_arguments)] // the two point lists, then what the solution needs
pub(super) fn solve_essential(
    e: &Fit,
    v1: &Vector<Point2f>,
    v2: &Vector<Point2f>,
    (p1, p2): (&[Point2f], &[Point2f]),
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
        v1,
        v2,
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
    let r = matrix3(&r).map_err(cv("reading the rotation"))?;
    let t = vector3(&t).map_err(cv("reading the translation"))?;
    let inliers = mask_vec(&mask, p1.len()).map_err(cv("reading the pose mask"))?;
    let yaw = yaw_of(&r);
    if let Some((r_imu, kk)) = known_rotation {
        // The rotation is known from the headings: re-estimate only the translation direction
        // (2 degrees of freedom instead of 5) and triangulate with it.
        if let Some((t_ref, xyz)) = refine_translation(&r_imu, &t, p1, p2, &inliers, &kk) {
            let z0 = ground_depth_on_axis(&xyz).ok_or(EstimateError::Degenerate {
                model,
                reason: Degeneracy::NoGroundDepth,
            })?;
            return Ok(Solved {
                centre: centre(r_imu.matrix(), &(t_ref * (altitude / z0))),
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
        let p = Vector3::new(
            points_at(&points, 0, i)? / w,
            points_at(&points, 1, i)? / w,
            points_at(&points, 2, i)? / w,
        );
        if p.iter().all(|v| v.is_finite()) && p.z > 0.0 {
            xyz.push(p);
        }
    }
    let z0 = ground_depth_on_axis(&xyz).ok_or(EstimateError::Degenerate {
        model,
        reason: Degeneracy::NoGroundDepth,
    })?;
    Ok(Solved {
        centre: centre(&r, &(t * (altitude / z0))),
        yaw,
        matrix: e.matrix,
        inliers,
    })
}

/// The camera rotation of a relative yaw `yaw` (camera z points down, so a counter-clockwise
/// turn seen from above is a rotation by `yaw` about camera z): `X₂ = R X₁ + t`.
pub(super) fn rotation_z(yaw: f64) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Rotation2::new(yaw).to_homogeneous())
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix.
fn smallest_eigenvector(m: Matrix3<f64>) -> Option<Vector3<f64>> {
    let eigen = SymmetricEigen::try_new(m, f64::EPSILON, 1000)?;
    let i = eigen.eigenvalues.argmin().0;
    let e = eigen.eigenvectors.column(i).into_owned();
    let n = e.norm();
    (n > 0.0 && n.is_finite()).then(|| e / n)
}

/// With the rotation `r` known, the epipolar constraint `t · (R x₁ × x₂) = 0` is linear in `t`:
/// `t` is the smallest eigenvector of `Σ nᵢ nᵢᵀ` (`nᵢ` the normalised constraint rows), refitted
/// once without the rows whose angular residual exceeds 3× the median. The sign follows
/// `t_hint` (recoverPose's cheirality-checked translation). Returns the unit translation and
/// the inliers triangulated in the first camera's frame.
fn refine_translation(
    r: &Rotation3<f64>,
    t_hint: &Vector3<f64>,
    p1: &[Point2f],
    p2: &[Point2f],
    inliers: &[bool],
    k: &Matrix3<f64>,
) -> Option<(Vector3<f64>, Vec<Vector3<f64>>)> {
    let (f, cx, cy) = (k[(0, 0)], k[(0, 2)], k[(1, 2)]);
    let norm = |p: Point2f| Vector3::new((f64::from(p.x) - cx) / f, (f64::from(p.y) - cy) / f, 1.0);
    let mut pairs = Vec::new();
    for (i, &inl) in inliers.iter().enumerate() {
        if inl {
            let (a, b) = (*p1.get(i)?, *p2.get(i)?);
            let x1 = norm(a);
            pairs.push((x1, r * x1, norm(b)));
        }
    }
    if pairs.len() < 8 {
        return None;
    }
    let rows: Vec<Vector3<f64>> = pairs
        .iter()
        .map(|(_, a, b)| {
            let n = a.cross(b);
            n / n.norm().max(1e-12)
        })
        .collect();
    let solve = |keep: &[bool]| {
        let m = rows
            .iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .fold(Matrix3::zeros(), |m, (row, _)| m + row * row.transpose());
        smallest_eigenvector(m)
    };
    let mut t = solve(&vec![true; rows.len()])?;
    let mut res: Vec<f64> = rows.iter().map(|row| row.dot(&t).abs()).collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = 3.0 * sorted[sorted.len() / 2].max(1e-9);
    let keep: Vec<bool> = res.iter().map(|&e| e <= limit).collect();
    if keep.iter().filter(|k| **k).count() >= 8 {
        t = solve(&keep)?;
        res = rows.iter().map(|row| row.dot(&t).abs()).collect();
    }
    if t.dot(t_hint) < 0.0 {
        t = -t;
    }
    // Triangulate: Z₁ a - Z₂ b = -t (least squares in Z₁, Z₂).
    let mut xyz = Vec::new();
    for ((x1, a, b), e) in pairs.iter().zip(&res) {
        if *e > limit {
            continue;
        }
        let (aa, ab, bb) = (a.dot(a), a.dot(b), b.dot(b));
        let (at, bt) = (a.dot(&t), b.dot(&t));
        let det = aa * bb - ab * ab;
        if det.abs() < 1e-12 {
            continue;
        }
        let z1 = (-at * bb + ab * bt) / det;
        let z2 = (aa * bt - ab * at) / det;
        if z1 > 0.0 && z2 > 0.0 && z1.is_finite() {
            xyz.push(x1 * z1);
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
