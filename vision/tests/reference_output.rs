//! Frames and estimates stay what they are: a few rendered frames hash to recorded values, and
//! a few estimates (homography, essential matrix with and without
//! the known rotation, in the three procedural environments) agree with the recorded ones to
//! 1e-9 relative. A change of the renderer or of the geometry that moves a pixel, or an
//! estimate by more than floating-point rounding, fails here: if it is meant, record the new
//! values and say why in the commit.

mod common;

use vision::{
    Camera, Environment, Headings, Model, ModelChoice, Pipeline, PipelineOptions, Pose, Renderer,
    Weather,
};

/// FNV-1a of the frame's bytes.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[test]
fn rendered_frames_are_byte_for_byte_the_recorded_ones() {
    let camera = Camera::default();
    let pose = Pose::new(7.3, -4.1, 12.0, 1.1);
    let foggy = Weather {
        fog: 0.02,
        sun: 0.7,
        noise: 3.0,
    };
    for (env, seed, clear, fog) in [
        (
            Environment::Neighborhood,
            11,
            0x0420_f69d_343e_f060_u64,
            0x58b0_1708_84a3_6ae4_u64,
        ),
        (
            Environment::Mountains,
            12,
            0xe722_199e_d8e7_6fe6,
            0xcac6_c7d7_fdb7_2745,
        ),
        (
            Environment::Karst,
            13,
            0x2899_d4a9_a5f1_0a97,
            0x1a82_8371_50b6_bd93,
        ),
    ] {
        let renderer = Renderer::new(&env, seed).expect("renderer");
        for (weather, want) in [(Weather::default(), clear), (foggy, fog)] {
            let frame = renderer.render(&camera, &pose, &weather).expect("render");
            assert_eq!(fnv1a(frame.data()), want, "{env} {weather:?}");
        }
    }
}

/// One recorded estimate: the pair `pair` of `common::random_pairs(seed, 5, 2, 10, 12)` in
/// `env`, the options, and what came out.
struct Recorded {
    env: Environment,
    seed: u64,
    pair: usize,
    model: ModelChoice,
    known_rotation: bool,
    chosen: Model,
    inliers: usize,
    /// `r`, `θ`, `dx`, `dy`, relative yaw, `dz`.
    values: [f64; 6],
}

#[test]
fn estimates_agree_with_the_recorded_ones_to_rounding() {
    let recorded = [
        Recorded {
            env: Environment::Neighborhood,
            seed: 11,
            pair: 0,
            model: ModelChoice::Auto,
            known_rotation: true,
            chosen: Model::Homography,
            inliers: 309,
            values: [
                6.828278577588526,
                1.6480754632639836,
                -0.527158402198602,
                6.807899261310041,
                -0.00027421609732648366,
                0.005738144138989624,
            ],
        },
        Recorded {
            env: Environment::Neighborhood,
            seed: 11,
            pair: 0,
            model: ModelChoice::Essential,
            known_rotation: false,
            chosen: Model::Essential,
            inliers: 164,
            values: [
                0.5206273561983487,
                4.793373330823284,
                0.04211659630881659,
                -0.5189210309261346,
                0.04991478558012924,
                1.815590900423706,
            ],
        },
        Recorded {
            env: Environment::Mountains,
            seed: 12,
            pair: 1,
            model: ModelChoice::Auto,
            known_rotation: true,
            chosen: Model::Essential,
            inliers: 431,
            values: [
                6.916940397438084,
                4.31980670450939,
                -2.6462520364702495,
                -6.390728802037211,
                0.0010561861317169563,
                -0.007626797995303128,
            ],
        },
        Recorded {
            env: Environment::Karst,
            seed: 13,
            pair: 2,
            model: ModelChoice::Essential,
            known_rotation: true,
            chosen: Model::Essential,
            inliers: 30,
            values: [
                7.671438895995531,
                0.9750999250292736,
                4.304331921290047,
                6.35009460137065,
                -0.08125135076266217,
                -0.015114189436161411,
            ],
        },
    ];
    let camera = Camera::default();
    for rec in &recorded {
        let renderer = Renderer::new(&rec.env, rec.seed).expect("renderer");
        let p = &common::random_pairs(rec.seed, 5, 2.0, 10.0, 12.0)[rec.pair];
        let a = renderer
            .render(&camera, &p.pred, &Weather::default())
            .expect("render pred");
        let b = renderer
            .render(&camera, &p.cur, &Weather::default())
            .expect("render cur");
        let options = PipelineOptions {
            model: rec.model,
            known_rotation: rec.known_rotation,
            ..PipelineOptions::default()
        };
        let est = Pipeline::new(&options)
            .expect("pipeline")
            .estimate(
                a.view(),
                b.view(),
                &camera,
                renderer.altitude_above_ground(&camera, &p.pred),
                Headings {
                    pred_rad: p.pred.heading_rad,
                    cur_rad: p.cur.heading_rad,
                },
            )
            .expect("estimate");
        let what = format!(
            "{} pair {} {:?} known rotation {}",
            rec.env, rec.pair, rec.model, rec.known_rotation
        );
        assert_eq!(est.diagnostics.model, rec.chosen, "{what}");
        assert_eq!(est.diagnostics.inliers, rec.inliers, "{what}");
        let got = [
            est.r,
            est.theta,
            est.dx,
            est.dy,
            est.diagnostics.rotation_rad,
            est.diagnostics.dz,
        ];
        for (name, (g, w)) in ["r", "theta", "dx", "dy", "yaw", "dz"]
            .iter()
            .zip(got.iter().zip(&rec.values))
        {
            assert!(
                (g - w).abs() <= 1e-9 * w.abs(),
                "{what}: {name} = {g:e}, recorded {w:e}"
            );
        }
    }
}
