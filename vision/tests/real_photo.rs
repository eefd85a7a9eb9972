//! On a real aerial photograph (OpenCV's `aero1.jpg`, Debian package `opencv-doc`) two crops
//! with a known pixel shift are recovered within 1 px; on the Oxford graffiti wall (real photographs
//! of a planar scene with strong perspective and a ground-truth homography) `Auto` falls back from a
//! rejected essential matrix to the homography and agrees with the ground truth.

use std::path::Path;

use vision::{
    Camera, EstimateError, Headings, Image, Model, ModelChoice, PipelineOptions, Rejection,
    estimate_relative,
};

const AERO1: &str = "/usr/share/doc/opencv-doc/examples/data/aero1.jpg";

#[test]
fn two_crops_of_aero1_with_a_known_shift_are_recovered_within_one_pixel() {
    let photo = Image::load(Path::new(AERO1)).expect("aero1.jpg (install opencv-doc)");
    let (w, h) = (400, 300);
    let camera = Camera::new(w, h, 90.0).expect("camera");
    let altitude = 10.0;
    let f = camera.focal_px();
    for (sx, sy) in [(37_i64, 0_i64), (0, 41), (-53, 22), (80, -60), (12, 9)] {
        let (x0, y0) = (120_i64, 90_i64);
        let a = photo.crop(x0 as u32, y0 as u32, w, h).expect("crop a");
        let b = photo
            .crop((x0 + sx) as u32, (y0 + sy) as u32, w, h)
            .expect("crop b");
        let e = estimate_relative(
            a.view(),
            b.view(),
            &camera,
            altitude,
            Headings::same(0.0),
            &PipelineOptions::default(),
        )
        .expect("estimate");
        // Heading 0: body forward = east = image up, body right = south = image right.
        let right_px = -e.dy * f / altitude;
        let down_px = -e.dx * f / altitude;
        assert!(
            (right_px - sx as f64).abs() < 1.0 && (down_px - sy as f64).abs() < 1.0,
            "shift ({sx}, {sy}) px recovered as ({right_px:.2}, {down_px:.2}) px"
        );
    }
}

/// The Oxford "graffiti" wall (Mikolajczyk et al.), real photographs of a planar scene: `graf3`
/// is taken about 40° off the wall's normal and turned about 20° against `graf1`.
const GRAF1: &str = "/usr/share/doc/opencv-doc/examples/data/graf1.png";
const GRAF3: &str = "/usr/share/doc/opencv-doc/examples/data/graf3.png";
/// The data set's ground-truth homography from `graf1` to `graf3` (pixels).
const H1TO3: &str = "/usr/share/doc/opencv-doc/examples/data/H1to3p.xml";

/// The ground-truth homography of `H1to3p.xml`, row-major.
fn ground_truth_homography() -> [[f64; 3]; 3] {
    let xml = std::fs::read_to_string(H1TO3).expect("H1to3p.xml (install opencv-doc)");
    let data = xml
        .split("<data>")
        .nth(1)
        .and_then(|s| s.split("</data>").next())
        .expect("a <data> block in H1to3p.xml");
    let v: Vec<f64> = data
        .split_whitespace()
        .map(|s| s.parse().expect("a number in H1to3p.xml"))
        .collect();
    assert_eq!(v.len(), 9, "H1to3p.xml holds a 3x3 matrix");
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
}

/// What the ground-truth homography says for the pipeline's convention (the plane at depth
/// `altitude` on the first camera's axis, the decomposition whose normal is closest to that
/// axis): the relative yaw (radians) and `(dx, dy)` of the second camera, heading 0.
fn ground_truth_pose(h: &[[f64; 3]; 3], camera: &Camera, altitude: f64) -> (f64, f64, f64) {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let k = Mat::from_slice_2d(&camera.intrinsics()).expect("K");
    let hm = Mat::from_slice_2d(h).expect("H");
    let (mut rs, mut ts, mut ns) = (Vector::<Mat>::new(), Vector::new(), Vector::new());
    opencv::calib3d::decompose_homography_mat(&hm, &k, &mut rs, &mut ts, &mut ns)
        .expect("decomposing the ground truth");
    let at = |m: &Mat, r: i32, c: i32| *m.at_2d::<f64>(r, c).expect("3x3 / 3x1 CV_64F");
    let best = (0..rs.len())
        .map(|i| {
            let (r, t, n) = (
                rs.get(i).expect("R"),
                ts.get(i).expect("t"),
                ns.get(i).expect("n"),
            );
            (at(&n, 2, 0), r, t)
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .expect("a decomposition");
    let (nz, r, t) = best;
    assert!(nz > 0.5, "the wall faces the first camera (n_z = {nz})");
    let d = altitude * nz;
    // Centre of camera 2 in camera-1 coordinates: -Rᵀ t d.
    let c: Vec<f64> = (0..3)
        .map(|j| -(0..3).map(|i| at(&r, i, j) * at(&t, i, 0) * d).sum::<f64>())
        .collect();
    let yaw = at(&r, 1, 0).atan2(at(&r, 0, 0));
    (yaw, -c[1], -c[0])
}

/// Mean distance (pixels) between where two homographies send a grid over the first image.
fn transfer_error(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3], w: f64, h: f64) -> f64 {
    let map = |m: &[[f64; 3]; 3], x: f64, y: f64| {
        let z = m[2][0] * x + m[2][1] * y + m[2][2];
        (
            (m[0][0] * x + m[0][1] * y + m[0][2]) / z,
            (m[1][0] * x + m[1][1] * y + m[1][2]) / z,
        )
    };
    let mut sum = 0.0;
    let mut n = 0.0;
    for i in 1..10 {
        for j in 1..10 {
            let (x, y) = (w * f64::from(i) / 10.0, h * f64::from(j) / 10.0);
            let (p, q) = (map(a, x, y), map(b, x, y));
            sum += (p.0 - q.0).hypot(p.1 - q.1);
            n += 1.0;
        }
    }
    sum / n
}

/// The case: on the real graffiti wall with about 20° of relative yaw, the score ratio
/// chooses the essential matrix (the wall is planar, but only half the matches are inliers),
/// whose ground depth fails; the homography alone succeeds. `Auto` must fall back to it, say
/// so, and agree with the data set's ground-truth homography.
#[test]
fn auto_falls_back_to_the_homography_on_the_graffiti_wall_and_agrees_with_the_ground_truth() {
    let a = Image::load(Path::new(GRAF1)).expect("graf1.png (install opencv-doc)");
    let b = Image::load(Path::new(GRAF3)).expect("graf3.png (install opencv-doc)");
    let camera = Camera::new(a.width(), a.height(), 90.0).expect("camera");
    let altitude = 10.0;
    let h_true = ground_truth_homography();
    let (yaw_true, dx_true, dy_true) = ground_truth_pose(&h_true, &camera, altitude);
    // The wall is tilted about 40° against graf3's camera: solve the rotation rather than
    // taking the headings' level one.
    let options = |model| PipelineOptions {
        model,
        known_rotation: false,
        ..PipelineOptions::default()
    };
    let headings = Headings {
        pred_rad: 0.0,
        cur_rad: 20f64.to_radians(),
    };
    let run = |model| {
        estimate_relative(
            a.view(),
            b.view(),
            &camera,
            altitude,
            headings,
            &options(model),
        )
    };

    // The essential matrix alone fails its ground depth (what `Auto` used to report).
    let essential = run(ModelChoice::Essential).expect_err("the essential matrix fails here");
    assert!(
        matches!(
            essential,
            EstimateError::Degenerate {
                model: Model::Essential,
                ..
            }
        ),
        "{essential}"
    );
    let homography = run(ModelChoice::Homography).expect("the homography alone succeeds");
    assert_eq!(
        homography.diagnostics.rejected, None,
        "no fallback without Auto"
    );

    let auto = run(ModelChoice::Auto).expect("Auto falls back to the homography");
    let d = &auto.diagnostics;
    let ratio = d.homography_score_ratio.expect("Auto scores both models");
    assert!(
        ratio <= 0.45,
        "the score ratio chose the essential matrix first (R_H = {ratio})"
    );
    assert_eq!(d.model, Model::Homography);
    let rejected = d.rejected.expect("the fallback is reported");
    assert_eq!(rejected.model, Model::Essential);
    assert!(
        matches!(rejected.reason, Rejection::Degenerate(_)),
        "{rejected}"
    );
    // The fallback is the homography's own estimate, bit for bit (same fit, same solution).
    assert_eq!((auto.dx, auto.dy), (homography.dx, homography.dy));

    let h_err = transfer_error(
        &d.matrix,
        &h_true,
        f64::from(a.width()),
        f64::from(a.height()),
    );
    let yaw_err = (d.rotation_rad - yaw_true).abs().to_degrees();
    let pos_err = (auto.dx - dx_true).hypot(auto.dy - dy_true);
    let r_true = dx_true.hypot(dy_true);
    println!(
        "graffiti: R_H {ratio:.3}, {rejected}; H transfer error {h_err:.2} px; yaw {:.2}° (truth {:.2}°); \
         (dx, dy) = ({:.3}, {:.3}) m, truth ({dx_true:.3}, {dy_true:.3}) m, error {pos_err:.3} m of {r_true:.3} m",
        d.rotation_rad.to_degrees(),
        yaw_true.to_degrees(),
        auto.dx,
        auto.dy
    );
    // Stated tolerances: 3 px mean transfer error over the image, 1.5° of yaw, 10 % of the
    // true distance.
    assert!(h_err < 3.0, "H transfer error {h_err:.2} px");
    assert!(yaw_err < 1.5, "yaw error {yaw_err:.2}°");
    assert!(
        pos_err < 0.1 * r_true,
        "position error {pos_err:.3} m of {r_true:.3} m"
    );
}

/// Without `Auto` there is no second chance: a fixed model's rejection is the error.
#[test]
fn a_fixed_model_never_falls_back() {
    let a = Image::load(Path::new(GRAF1)).expect("graf1.png (install opencv-doc)");
    let b = Image::load(Path::new(GRAF3)).expect("graf3.png (install opencv-doc)");
    let camera = Camera::new(a.width(), a.height(), 90.0).expect("camera");
    // 0° given while the wall turned about 20°: the homography's rotation contradicts it.
    let options = PipelineOptions {
        model: ModelChoice::Homography,
        ..PipelineOptions::default()
    };
    let e = estimate_relative(
        a.view(),
        b.view(),
        &camera,
        10.0,
        Headings::same(0.0),
        &options,
    )
    .expect_err("the homography's yaw contradicts the headings");
    assert!(
        matches!(
            e,
            EstimateError::Degenerate {
                model: Model::Homography,
                reason: vision::Degeneracy::RotationDisagrees { .. }
            }
        ),
        "{e}"
    );
}
