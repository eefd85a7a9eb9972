//! Sign conventions: a drone east of its predecessor gets θ = 0, north θ = π/2, west π, south
//! 3π/2, whatever the (common or differing) headings.

use std::f64::consts::{FRAC_PI_2, PI};

use vision::{
    Camera, Environment, Headings, PipelineOptions, Pose, Renderer, Weather, estimate_relative,
    wrap_pi,
};

fn estimate(renderer: &Renderer, pred: Pose, cur: Pose) -> vision::RelativeEstimate {
    let camera = Camera::default();
    let a = renderer
        .render(&camera, &pred, &Weather::default())
        .expect("render");
    let b = renderer
        .render(&camera, &cur, &Weather::default())
        .expect("render");
    let headings = Headings {
        pred_rad: pred.heading_rad,
        cur_rad: cur.heading_rad,
    };
    estimate_relative(
        a.view(),
        b.view(),
        &camera,
        pred.altitude,
        headings,
        &PipelineOptions::default(),
    )
    .expect("estimate")
}

#[test]
fn east_is_zero_north_is_half_pi_for_every_heading() {
    let renderer = Renderer::new(&Environment::Neighborhood, 3).expect("renderer");
    let cases = [
        (4.0, 0.0, 0.0),
        (0.0, 4.0, FRAC_PI_2),
        (-4.0, 0.0, PI),
        (0.0, -4.0, 1.5 * PI),
    ];
    for heading_deg in [0.0_f64, 30.0, 90.0, -135.0] {
        let h = heading_deg.to_radians();
        for (dx, dy, theta) in cases {
            let pred = Pose::new(10.0, -5.0, 12.0, h);
            let cur = Pose::new(10.0 + dx, -5.0 + dy, 12.0, h);
            let e = estimate(&renderer, pred, cur);
            assert!(
                (0.0..std::f64::consts::TAU).contains(&e.theta),
                "θ {} outside [0, 2π)",
                e.theta
            );
            assert!(
                wrap_pi(e.theta - theta).abs() < 1.0_f64.to_radians(),
                "heading {heading_deg}°, offset ({dx}, {dy}): θ = {}°",
                e.theta.to_degrees()
            );
            assert!(
                (e.dx - dx).abs() < 0.1 && (e.dy - dy).abs() < 0.1,
                "heading {heading_deg}°: ({}, {}) for ({dx}, {dy})",
                e.dx,
                e.dy
            );
        }
    }
}

#[test]
fn differing_headings_still_give_world_axes_and_the_right_relative_yaw() {
    let renderer = Renderer::new(&Environment::Neighborhood, 4).expect("renderer");
    let pred = Pose::new(0.0, 0.0, 12.0, 0.4);
    let cur = Pose::new(3.0, 2.0, 12.0, 0.4 + 0.25);
    let e = estimate(&renderer, pred, cur);
    assert!(
        (e.dx - 3.0).abs() < 0.1 && (e.dy - 2.0).abs() < 0.1,
        "({}, {})",
        e.dx,
        e.dy
    );
    assert!(
        (e.diagnostics.rotation_rad - 0.25).abs() < 0.02,
        "relative yaw {}",
        e.diagnostics.rotation_rad
    );
}

#[test]
fn identical_frames_are_a_typed_error_not_a_zero() {
    let renderer = Renderer::new(&Environment::Neighborhood, 5).expect("renderer");
    let camera = Camera::default();
    let pose = Pose::new(0.0, 0.0, 12.0, 0.0);
    let a = renderer
        .render(
            &camera,
            &pose,
            &Weather {
                noise: 0.0,
                ..Weather::default()
            },
        )
        .expect("render");
    let err = estimate_relative(
        a.view(),
        a.view(),
        &camera,
        12.0,
        Headings::same(0.0),
        &PipelineOptions::default(),
    );
    assert!(err.is_err(), "identical frames gave {err:?}");
}

#[test]
fn featureless_frames_are_too_few_features() {
    let camera = Camera::default();
    let flat = vision::Image::from_rgb(640, 480, vec![128; 640 * 480 * 3]).expect("image");
    let err = estimate_relative(
        flat.view(),
        flat.view(),
        &camera,
        12.0,
        Headings::same(0.0),
        &PipelineOptions::default(),
    )
    .expect_err("a flat grey frame has no features");
    assert!(
        matches!(err, vision::EstimateError::TooFewFeatures { .. }),
        "{err}"
    );
}
