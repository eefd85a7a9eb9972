//! Camera attitude: a level attitude renders the pixels of the renderer before attitudes
//! existed; a tilt moves the ground point at the image centre by `altitude · tan(tilt)`
//! (located in real pixels); de-rotating the matched points by the true attitudes removes most
//! of the error a 5° tilt causes.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use vision::{
    Attitude, Attitudes, Camera, Environment, Headings, Image, Pipeline, PipelineOptions, Pose,
    Renderer, Weather,
};

/// The frames in `tests/data/level/` were rendered by `swarm render --width 96 --height 72
/// --fog 0.02 --noise 1.5 --x 3 --y -4 --altitude 12 --heading 25 --seed 11` built from the
/// commit before attitudes were added.
#[test]
fn a_level_attitude_renders_the_pixels_rendered_before_attitudes_existed() {
    let camera = Camera::new(96, 72, 90.0).expect("camera");
    let pose = Pose::new(3.0, -4.0, 12.0, 25f64.to_radians());
    let weather = Weather {
        fog: 0.02,
        sun: 1.0,
        noise: 1.5,
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/level");
    for env in Environment::procedural() {
        let before = Image::load(&dir.join(format!("{}.png", env.name()))).expect("reference");
        let renderer = Renderer::new(&env, 11).expect("renderer");
        let level = renderer
            .render_tilted(&camera, &pose, &Attitude::LEVEL, &weather)
            .expect("render");
        let differing = before
            .data()
            .iter()
            .zip(level.data())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "{env}: {differing} bytes differ from before");
        assert_eq!(
            renderer.render(&camera, &pose, &weather).expect("render"),
            level,
            "{env}"
        );
    }
}

/// Sum of squared grey differences between the `2h+1` square patch of `a` at `(ua, va)` and
/// that of `b` at `(ub, vb)`.
fn ssd(a: &[u8], b: &[u8], w: usize, (ua, va): (usize, usize), (ub, vb): (usize, usize)) -> f64 {
    let h = 20usize;
    let mut sum = 0.0;
    for dv in 0..=2 * h {
        for du in 0..=2 * h {
            let pa = a[(va + dv - h) * w + ua + du - h];
            let pb = b[(vb + dv - h) * w + ub + du - h];
            sum += (f64::from(pa) - f64::from(pb)).powi(2);
        }
    }
    sum
}

/// Where the level frame shows the patch at the centre of the tilted frame: the SSD minimum
/// over a ±60 px window, refined to sub-pixel by a parabola through its neighbours.
fn locate_centre(tilted: &Image, level: &Image) -> (f64, f64) {
    let (a, b) = (tilted.view().to_gray(), level.view().to_gray());
    let w = level.width() as usize;
    let (cx, cy) = (w / 2, level.height() as usize / 2);
    let mut best = (f64::MAX, cx, cy);
    for v in cy - 60..=cy + 60 {
        for u in cx - 60..=cx + 60 {
            let e = ssd(&a, &b, w, (cx, cy), (u, v));
            if e < best.0 {
                best = (e, u, v);
            }
        }
    }
    let (e0, u, v) = best;
    let sub = |em: f64, ep: f64| {
        let den = em - 2.0 * e0 + ep;
        if den > 0.0 {
            0.5 * (em - ep) / den
        } else {
            0.0
        }
    };
    let du = sub(
        ssd(&a, &b, w, (cx, cy), (u - 1, v)),
        ssd(&a, &b, w, (cx, cy), (u + 1, v)),
    );
    let dv = sub(
        ssd(&a, &b, w, (cx, cy), (u, v - 1)),
        ssd(&a, &b, w, (cx, cy), (u, v + 1)),
    );
    (u as f64 + du, v as f64 + dv)
}

#[test]
fn a_tilt_moves_the_ground_point_at_the_image_centre_by_altitude_times_its_tangent() {
    let camera = Camera::default();
    let renderer = Renderer::new(&Environment::Neighborhood, 3).expect("renderer");
    let weather = Weather {
        fog: 0.0,
        sun: 1.0,
        noise: 0.0,
    };
    let altitude = 12.0;
    let pose = Pose::new(1.5, -2.0, altitude, 0.4);
    let level = renderer.render(&camera, &pose, &weather).expect("level");
    let focal = camera.focal_px();
    for k in [2.0f64, 5.0] {
        let t = k.to_radians().tan();
        // Nose up k°: the centre's ground point is altitude · tan k ahead, which the level
        // camera sees focal · tan k above its centre; right side down: to the left.
        for (attitude, want) in [
            (Attitude::from_degrees(0.0, k), (320.0, 240.0 - focal * t)),
            (Attitude::from_degrees(k, 0.0), (320.0 - focal * t, 240.0)),
        ] {
            let tilted = renderer
                .render_tilted(&camera, &pose, &attitude, &weather)
                .expect("tilted");
            let (u, v) = locate_centre(&tilted, &level);
            let moved_m = ((u - 320.0).hypot(v - 240.0)) * altitude / focal;
            assert!(
                (u - want.0).abs() < 0.5 && (v - want.1).abs() < 0.5,
                "{attitude:?}: centre found at ({u:.2}, {v:.2}), expected ({:.2}, {:.2})",
                want.0,
                want.1
            );
            assert!(
                (moved_m - altitude * t).abs() < 0.5 * altitude / focal,
                "{attitude:?}: moved {moved_m:.3} m, altitude · tan = {:.3} m",
                altitude * t
            );
        }
    }
}

#[test]
fn a_tilt_the_camera_cannot_look_down_with_is_an_error_naming_the_axis() {
    let renderer = Renderer::new(&Environment::Neighborhood, 3).expect("renderer");
    let pose = Pose::new(0.0, 0.0, 12.0, 0.0);
    let err = renderer
        .render_tilted(
            &Camera::default(),
            &pose,
            &Attitude::from_degrees(0.0, 45.0),
            &Weather::default(),
        )
        .expect_err("too steep");
    let text = format!(
        "{err}: {}",
        std::error::Error::source(&err).expect("source")
    );
    assert!(text.contains("`pitch` = 45"), "{text}");
}

/// Mean distance error (m) of the estimates of `n` seeded pairs whose cameras are tilted by
/// `tilt_deg` in random directions, with and without de-rotation; and the failures of each.
fn tilted_errors(tilt_deg: f64, n: usize) -> ([f64; 2], [usize; 2]) {
    let camera = Camera::default();
    let renderer = Renderer::new(&Environment::Neighborhood, 7).expect("renderer");
    let weather = Weather::default();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(15);
    let mut level = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let mut imu = Pipeline::new(&PipelineOptions {
        use_attitude: true,
        ..PipelineOptions::default()
    })
    .expect("pipeline");
    let (mut sum, mut ok, mut failed) = ([0.0; 2], [0usize; 2], [0usize; 2]);
    let tilt = |rng: &mut Xoshiro256PlusPlus| {
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        Attitude::from_degrees(tilt_deg * a.cos(), tilt_deg * a.sin())
    };
    for _ in 0..n {
        let (x, y) = (rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0));
        let d = rng.random_range(3.0..10.0);
        let b = rng.random_range(0.0..std::f64::consts::TAU);
        let (dx, dy) = (d * b.cos(), d * b.sin());
        let pred = Pose::new(x, y, 12.0, 0.0);
        let cur = Pose::new(x + dx, y + dy, 12.0, 0.0);
        let attitudes = Attitudes {
            pred: tilt(&mut rng),
            cur: tilt(&mut rng),
        };
        let a = renderer
            .render_tilted(&camera, &pred, &attitudes.pred, &weather)
            .expect("pred");
        let c = renderer
            .render_tilted(&camera, &cur, &attitudes.cur, &weather)
            .expect("cur");
        for (i, p) in [&mut level, &mut imu].into_iter().enumerate() {
            match p.estimate_tilted(
                a.view(),
                c.view(),
                &camera,
                12.0,
                Headings::same(0.0),
                attitudes,
            ) {
                Ok(e) => {
                    sum[i] += (e.dx - dx).hypot(e.dy - dy);
                    ok[i] += 1;
                }
                Err(_) => failed[i] += 1,
            }
        }
    }
    (
        [sum[0] / ok[0].max(1) as f64, sum[1] / ok[1].max(1) as f64],
        failed,
    )
}

#[test]
fn derotating_by_the_true_attitudes_removes_most_of_the_error_of_a_five_degree_tilt() {
    let ([without, with], failed) = tilted_errors(5.0, 8);
    eprintln!(
        "5° tilt: mean error {without:.3} m level, {with:.3} m de-rotated, failures {failed:?}"
    );
    assert!(failed[1] <= 1, "de-rotated estimates failed: {failed:?}");
    // A 5° tilt of each camera moves its view by ~12 m · tan 5° ≈ 1 m.
    assert!(
        without > 1.0,
        "the tilt should hurt the level pipeline: {without:.3} m"
    );
    // Measured: 1.73 m level, 0.004 m de-rotated (8 pairs).
    assert!(
        with < without / 50.0,
        "de-rotated {with:.3} m vs level {without:.3} m"
    );
}
