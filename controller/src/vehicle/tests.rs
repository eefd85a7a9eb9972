use super::*;
use crate::motion::Vec2;

fn calm_unlimited(tau: f64) -> QuadrotorParams {
    QuadrotorParams {
        max_thrust_n: f64::INFINITY,
        max_tilt_deg: 90.0,
        attitude_time_constant_s: tau,
        ..QuadrotorParams::DEFAULT
    }
}

/// The x-position of a quadrotor after a 1 m step set-point, every step `h`, for `secs`.
fn step_response(p: QuadrotorParams, secs: f64) -> Vec<f64> {
    let mut q = Quadrotor::new(p, Vec2::zeros(), 1);
    q.command(SetPoint::hold(Vec2::new(1.0, 0.0)));
    let n = (secs / p.step_s).round() as usize;
    (0..n)
        .map(|_| {
            q.step(p.step_s);
            q.state().position.x
        })
        .collect()
}

/// (overshoot, peak time, 2 % settling time) of a unit step response sampled every `h`.
fn metrics(xs: &[f64], h: f64) -> (f64, f64, f64) {
    let (ipk, pk) = xs
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |b, (i, &x)| if x > b.1 { (i, x) } else { b });
    let last_out = xs.iter().rposition(|x| (x - 1.0).abs() > 0.02).unwrap_or(0);
    (pk - 1.0, (ipk + 1) as f64 * h, (last_out + 1) as f64 * h)
}

#[test]
fn the_kinematic_vehicle_is_at_its_set_point_at_once() {
    let mut k = Kinematic::new(Vec2::new(1.0, 2.0));
    k.command(SetPoint {
        position: Vec2::new(3.0, -1.0),
        velocity: Vec2::new(0.5, 0.0),
    });
    k.step(0.25);
    let s = k.state();
    assert_eq!(s.position, Vec2::new(3.0, -1.0));
    assert_eq!(s.velocity, Vec2::new(0.5, 0.0));
    assert_eq!(s.tilt, Vec2::zeros());
}

#[test]
fn without_attitude_lag_the_step_response_is_the_second_order_system_of_the_gains() {
    let p = calm_unlimited(0.0);
    let (wn, z) = (p.natural_frequency(), p.damping_ratio());
    assert!((wn - 2.0).abs() < 1e-12 && (z - 0.7).abs() < 1e-12);
    let xs = step_response(p, 8.0);
    let wd = wn * (1.0 - z * z).sqrt();
    for (i, x) in xs.iter().enumerate() {
        let t = (i + 1) as f64 * p.step_s;
        let exact = 1.0
            - (-z * wn * t).exp() * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin());
        assert!((x - exact).abs() < 1e-8, "t = {t}: {x} vs {exact}");
    }
    let (os, tp, ts) = metrics(&xs, p.step_s);
    let os_pred = (-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp();
    let tp_pred = std::f64::consts::PI / wd;
    let ts_envelope = -(0.02 * (1.0 - z * z).sqrt()).ln() / (z * wn);
    assert!((os - os_pred).abs() < 1e-4, "overshoot {os} vs {os_pred}");
    assert!((tp - tp_pred).abs() <= p.step_s, "peak {tp} vs {tp_pred}");
    assert!(
        ts <= ts_envelope && ts >= 0.85 * 4.0 / (z * wn),
        "settling {ts} vs ≤ {ts_envelope}"
    );
}

#[test]
fn the_default_attitude_lag_changes_overshoot_and_settling_by_little() {
    let p = calm_unlimited(QuadrotorParams::DEFAULT.attitude_time_constant_s);
    let (os, _, ts) = metrics(&step_response(p, 8.0), p.step_s);
    let (os0, _, ts0) = metrics(&step_response(calm_unlimited(0.0), 8.0), p.step_s);
    // τ = 0.05 s against the outer loop's 1/(ζ ω_n) = 0.71 s: documented as within 2.5
    // percentage points of overshoot and 15 % of settling time.
    assert!(os > os0 && os - os0 < 0.025, "overshoot {os} vs {os0}");
    assert!((ts - ts0).abs() < 0.15 * ts0, "settling {ts} vs {ts0}");
}

#[test]
fn halving_the_step_changes_the_step_response_by_less_than_1e_8_m() {
    let p = QuadrotorParams::DEFAULT;
    let coarse = step_response(p, 6.0);
    let fine = step_response(
        QuadrotorParams {
            step_s: p.step_s / 2.0,
            ..p
        },
        6.0,
    );
    let worst = coarse
        .iter()
        .enumerate()
        .map(|(i, x)| (x - fine[2 * i + 1]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "{worst}");
    assert!(worst > 0.0);
}

#[test]
fn the_tilt_limit_caps_the_tilt_and_slows_the_response() {
    let p = QuadrotorParams {
        max_tilt_deg: 10.0,
        ..QuadrotorParams::DEFAULT
    };
    let mut q = Quadrotor::new(p, Vec2::zeros(), 1);
    q.command(SetPoint::hold(Vec2::new(20.0, 0.0)));
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        q.step(p.step_s);
        worst = worst.max(q.state().tilt_angle());
    }
    assert!(worst <= 10f64.to_radians() + 1e-9, "{}", worst.to_degrees());
    assert!(worst > 9.9f64.to_radians());
}

#[test]
fn zero_wind_and_no_limits_reproduce_the_kinematic_endpoint_of_a_path() {
    let p = calm_unlimited(QuadrotorParams::DEFAULT.attitude_time_constant_s);
    let start = Vec2::new(2.0, -1.0);
    let d = Vec2::new(3.0, 4.0);
    let duration = d.norm() / 1.0;
    let mut q = Quadrotor::new(p, start, 9);
    let mut k = Kinematic::new(start);
    let steps = (duration / p.step_s).ceil() as usize;
    for i in 1..=steps + 4000 {
        let s = ((i as f64 * p.step_s) / duration).min(1.0);
        let sp = SetPoint {
            position: start + d * s,
            velocity: if s < 1.0 { d / duration } else { Vec2::zeros() },
        };
        q.command(sp);
        k.command(sp);
        q.step(p.step_s);
        k.step(p.step_s);
    }
    let err = (q.state().position - k.state().position).norm();
    assert!(err < 1e-6, "{err}");
    assert!(q.state().velocity.norm() < 1e-6);
}

#[test]
fn in_a_steady_mean_wind_the_drone_hovers_at_the_predicted_offset() {
    let p = QuadrotorParams {
        wind: WindParams {
            speed_mps: 8.0,
            direction_deg: 90.0,
            turbulence: false,
        },
        ..QuadrotorParams::DEFAULT
    };
    let mut q = Quadrotor::new(p, Vec2::zeros(), 3);
    let start = q.state().position;
    for _ in 0..1000 {
        q.step(p.step_s);
    }
    let mean = DrydenAxis::at(8.0, p.altitude_m).mean_mps;
    let offset = p.drag_ns_per_m / p.mass_kg * mean / p.position_gain;
    assert!((q.state().position - start).norm() < 1e-9);
    assert!(
        (start - Vec2::new(0.0, offset)).norm() < 1e-9,
        "{start:?} vs {offset}"
    );
    assert!(q.state().tilt.y < 0.0, "leans into the wind");
}

#[test]
fn the_low_altitude_dryden_parameters_follow_mil_f_8785c() {
    // At 1,000 ft the low-altitude formulas give σ_u = σ_w and L_u = 1,000 ft.
    let a = DrydenAxis::at(10.0, 1000.0 * dryden::FOOT_M);
    assert!((a.sigma_mps - 1.0).abs() < 1e-12);
    assert!((a.scale_m - 1000.0 * dryden::FOOT_M).abs() < 1e-9);
    // At 20 ft the mean wind is W20 itself.
    let b = DrydenAxis::at(10.0, 20.0 * dryden::FOOT_M);
    assert!((b.mean_mps - 10.0).abs() < 1e-12);
    // At 100 ft: σ_u / σ_w = 1 / (0.177 + 0.0823)^0.4 and L = 100 / (0.2593)^1.2 ft.
    let c = DrydenAxis::at(10.0, 100.0 * dryden::FOOT_M);
    assert!((c.sigma_mps - 1.0 / 0.2593f64.powf(0.4)).abs() < 1e-9);
    assert!((c.scale_m / dryden::FOOT_M - 100.0 / 0.2593f64.powf(1.2)).abs() < 1e-6);
}

/// Variance and autocorrelation at `lags` of `n` samples of one gust axis.
fn gust_statistics(dt: f64, n: usize, v_axis: bool, lags: &[usize]) -> (f64, Vec<f64>, DrydenAxis) {
    let wind = WindParams {
        speed_mps: 10.0,
        direction_deg: 30.0,
        turbulence: true,
    };
    let mut d = Dryden::new(wind, 30.0, dt, 2024);
    let xs: Vec<f64> = (0..n)
        .map(|_| {
            d.advance();
            let (u, v) = d.gust();
            if v_axis { v } else { u }
        })
        .collect();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    let rho = lags
        .iter()
        .map(|&l| {
            let c: f64 = xs[..n - l]
                .iter()
                .zip(&xs[l..])
                .map(|(a, b)| (a - mean) * (b - mean))
                .sum();
            c / (n - l) as f64 / var
        })
        .collect();
    (var, rho, d.axis())
}

#[test]
fn the_dryden_gusts_have_the_models_variance_and_correlation() {
    // Seed 2024, 400,000 samples at dt = T/8 (≈ 50,000 correlation times): the standard error
    // of the variance is about 1 % and of a correlation about 0.01, so the tolerances (6 % and
    // 0.04) fail only for a wrong filter.
    let probe = DrydenAxis::at(10.0, 30.0);
    let dt = probe.time_s / 8.0;
    let lags = [4usize, 8, 16];
    for v_axis in [false, true] {
        let (var, rho, axis) = gust_statistics(dt, 400_000, v_axis, &lags);
        let s2 = axis.sigma_mps.powi(2);
        assert!(
            (var / s2 - 1.0).abs() < 0.06,
            "v_axis {v_axis}: var {var} vs σ² {s2}"
        );
        for (l, r) in lags.iter().zip(&rho) {
            let x = *l as f64 * dt / axis.time_s;
            let want = if v_axis {
                (-x).exp() * (1.0 - x / 2.0)
            } else {
                (-x).exp()
            };
            assert!(
                (r - want).abs() < 0.04,
                "v_axis {v_axis} lag {x} T: {r} vs {want}"
            );
        }
    }
}

#[test]
fn the_gusts_keep_their_variance_at_the_integration_step() {
    // The discretization is exact for any step: at the 5 ms step (60,000 samples ≈ 13 T) the
    // variance is within the wider tolerance such a short record allows.
    let (var, rho, axis) = gust_statistics(0.005, 60_000, false, &[1]);
    let r1 = (-(0.005 / axis.time_s)).exp();
    assert!(var > 0.3 * axis.sigma_mps.powi(2) && var < 2.0 * axis.sigma_mps.powi(2));
    assert!((rho[0] - r1).abs() < 1e-3, "{} vs {r1}", rho[0]);
}

#[test]
fn the_same_seed_gives_the_same_gusts_and_drones_get_their_own() {
    let w = WindParams {
        speed_mps: 5.0,
        direction_deg: 0.0,
        turbulence: true,
    };
    let run = |seed| {
        let mut d = Dryden::new(w, 10.0, 0.01, seed);
        (0..100)
            .map(|_| {
                d.advance();
                d.wind()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(wind_seed(7, 1)), run(wind_seed(7, 1)));
    assert_ne!(run(wind_seed(7, 1)), run(wind_seed(7, 2)));
}

#[test]
fn bad_parameters_are_named() {
    let cases: [(QuadrotorParams, &str); 5] = [
        (
            QuadrotorParams {
                mass_kg: 0.0,
                ..QuadrotorParams::DEFAULT
            },
            "mass_kg",
        ),
        (
            QuadrotorParams {
                max_thrust_n: 10.0,
                ..QuadrotorParams::DEFAULT
            },
            "max_thrust_n",
        ),
        (
            QuadrotorParams {
                max_tilt_deg: 95.0,
                ..QuadrotorParams::DEFAULT
            },
            "max_tilt_deg",
        ),
        (
            QuadrotorParams {
                velocity_gain: f64::NAN,
                ..QuadrotorParams::DEFAULT
            },
            "velocity_gain",
        ),
        (
            QuadrotorParams {
                step_s: 0.2,
                ..QuadrotorParams::DEFAULT
            },
            "step_s",
        ),
    ];
    for (p, field) in cases {
        let e = p.validate().expect_err(field);
        assert_eq!(e.field, field, "{e}");
    }
    assert_eq!(QuadrotorParams::DEFAULT.validate(), Ok(()));
}
