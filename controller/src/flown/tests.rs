//! The flown motion's tests.

use super::*;
use proptest::prelude::*;

fn lattice<'a>(
    q: LogPolarQuantizer,
    targets: &'a [Cell],
    r: (i64, i64),
    a: (i64, i64),
) -> Lattice<'a> {
    Lattice {
        quantizer: q,
        omega: Omega::new(0.6).expect("omega"),
        d_min: 2.0,
        d_max: 20.0,
        targets,
        radial: r,
        angular: a,
    }
}

fn spec(path: PathKind, schedule: Schedule, skew: SkewSpec) -> FlightSpec<'static> {
    FlightSpec {
        path,
        schedule,
        offsets: &[],
        skew,
        perception: PerceptionClass::Exact,
        speed_mps: 5.0,
        tracking_error_m: 0.0,
        tracks_exactly: true,
    }
}

#[test]
fn the_issue_chord_is_found_and_log_polar_paths_avoid_it() {
    // Targets (7, 0) x3, z_r = (-3, -2, 5), lifted z_θ = (-3, 3, 0): follower 1 flies
    // (4, 13) -> (5, 1), a straight chord 1.906 m from its predecessor.
    let q = LogPolarQuantizer::new(1.25, 16).expect("q");
    let t = [Cell::new(7, 0); 3];
    let l = lattice(q, &t, (-3, 5), (-3, 3));
    let r = check_flight(
        &l,
        &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
    );
    let c = r.get("motion_consecutive").expect("check");
    assert!(!c.holds, "{c:?}");
    assert!(r.min_consecutive_m < 1.907, "{}", r.min_consecutive_m);
    assert!(c.reason.as_deref().is_some_and(|s| s.contains("log-polar")));
    let r = check_flight(
        &l,
        &spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest),
    );
    let c = r.get("motion_consecutive").expect("check");
    assert!(c.holds, "{c:?}");
    assert!((r.min_consecutive_m - q.radial_value(4)).abs() < 1e-9);
}

#[test]
fn the_chord_minimum_matches_a_fine_sampling_of_every_transition() {
    let q = LogPolarQuantizer::new(1.3, 12).expect("q");
    let t = [Cell::new(6, 3), Cell::new(5, 9)];
    let l = lattice(q, &t, (-2, 1), (-2, 2));
    let r = check_flight(
        &l,
        &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
    );
    let mut sampled = f64::INFINITY;
    let omega = l.omega;
    for (i, tc) in t.iter().enumerate() {
        let _ = i;
        for (zr, zr2) in transitions(omega, -2, 1) {
            for (za, za2) in transitions(omega, -2, 2) {
                let c1 = Cell::new(tc.k + zr as i32, q.sector_add(tc.s, za));
                let c2 = Cell::new(tc.k + zr2 as i32, q.sector_add(tc.s, za2));
                let (p, p2) = (vec_of(&q, c1), vec_of(&q, c2));
                for j in 0..=2000 {
                    let s = j as f64 / 2000.0;
                    sampled = sampled.min(norm(p + (p2 - p) * s));
                }
            }
        }
    }
    assert!(r.min_consecutive_m <= sampled + 1e-12);
    assert!(
        r.min_consecutive_m >= sampled - 1e-3,
        "{} vs {sampled}",
        r.min_consecutive_m
    );
}

proptest! {
    /// The any-pair bound never exceeds the distance of any configuration of the box, nor
    /// of any point on the chords between box cells.
    #[test]
    fn the_any_pair_bound_is_below_every_configuration_of_the_box(
        ks in proptest::collection::vec(4i32..9, 3..5),
        ss in proptest::collection::vec(0u32..16, 3..5),
        picks in proptest::collection::vec((0i64..3, 0i64..3, 0i64..3, 0i64..3, 0.0f64..=1.0), 5),
    ) {
        let n = ks.len().min(ss.len());
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let t: Vec<Cell> = (0..n).map(|i| Cell::new(ks[i], ss[i])).collect();
        let l = Lattice { d_min: 0.5, ..lattice(q, &t, (-1, 1), (-1, 1)) };
        let r = check_flight(&l, &spec(PathKind::Straight, Schedule::Async, SkewSpec::AtRest));
        let bound = r.min_any_lower_bound_m.expect("bound");
        let (a, b) = r.min_any_pair.expect("pair");
        prop_assert!(b >= a + 2);
        // Every pair of drones: the sum over any configuration with chords.
        for a in 0..n - 1 {
            for b in a + 2..=n {
                let mut sum = Vec2::zeros();
                for i in a..b {
                    let (z1, w1, z2, w2, s) = picks[i % picks.len()];
                    let c1 = Cell::new(t[i].k + z1 as i32 - 1, q.sector_add(t[i].s, w1 - 1));
                    let c2 = Cell::new(t[i].k + z2 as i32 - 1, q.sector_add(t[i].s, w2 - 1));
                    let (p, p2) = (vec_of(&q, c1), vec_of(&q, c2));
                    sum += p + (p2 - p) * s;
                }
                prop_assert!(bound <= norm(sum) + 1e-9, "bound {} > {} for ({}, {})", bound, norm(sum), a, b);
            }
        }
    }
}

#[test]
fn a_v_formation_lets_two_non_consecutive_drones_meet() {
    // Followers alternate left and right of the leader's line: 1 and 3 can coincide.
    let q = LogPolarQuantizer::new(1.25, 16).expect("q");
    let t = [
        Cell::new(5, 6),
        Cell::new(7, 12),
        Cell::new(7, 4),
        Cell::new(7, 12),
    ];
    let l = lattice(q, &t, (-2, 2), (-1, 1));
    let r = check_flight(
        &l,
        &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
    );
    let c = r.get("motion_any_pair").expect("check");
    assert!(!c.holds, "{c:?}");
    let (a, b) = r.min_any_pair.expect("pair");
    assert!(b >= a + 2);
    assert!(
        c.reason
            .as_deref()
            .is_some_and(|s| s.contains(&format!("drones {a} and {b}")))
    );
}

#[test]
fn async_needs_a_skew_bound_only_where_other_pairs_can_move() {
    let q = LogPolarQuantizer::new(1.25, 16).expect("q");
    for n in [2usize, 3] {
        assert!((1..=n).all(|m| concurrent_ahead(m, n) == 0));
    }
    assert_eq!(concurrent_ahead(3, 4), 1);
    assert_eq!(concurrent_ahead(4, 4), 1);
    assert_eq!(concurrent_ahead(5, 6), 2);
    let t = [Cell::new(7, 8); 6];
    let l = lattice(q, &t, (-1, 1), (-1, 1));
    let r = check_flight(
        &l,
        &spec(PathKind::Straight, Schedule::Async, SkewSpec::Unbounded),
    );
    let c = r.get("capture_skew").expect("check");
    assert!(
        !c.holds
            && c.reason
                .as_deref()
                .is_some_and(|s| s.contains("run.max_skew_ms"))
    );
    let r = check_flight(
        &l,
        &spec(
            PathKind::Straight,
            Schedule::Async,
            SkewSpec::Bounded { max_skew_s: 0.01 },
        ),
    );
    let c = r.get("capture_skew").expect("check");
    assert!(c.holds, "{c:?}");
    // 2 motions ahead x 5 m/s x 10 ms = 0.1 m for follower 5.
    assert!((r.skew_error_m[4] - 0.1).abs() < 1e-12);
    let r = check_flight(
        &l,
        &spec(
            PathKind::Straight,
            Schedule::Async,
            SkewSpec::Bounded { max_skew_s: 0.5 },
        ),
    );
    let c = r.get("capture_skew").expect("check");
    assert!(!c.holds, "{c:?}");
    let r = check_flight(
        &l,
        &spec(
            PathKind::Straight,
            Schedule::Sequential,
            SkewSpec::Unbounded,
        ),
    );
    assert!(r.checks.iter().all(|c| c.id != "capture_skew" || c.holds));
}

#[test]
fn an_offset_that_leaves_its_cell_is_refused() {
    let q = LogPolarQuantizer::new(1.25, 16).expect("q");
    let t = [Cell::new(7, 0); 2];
    let l = lattice(q, &t, (-1, 1), (0, 0));
    // 0.4 m outward at r = 4.77 m is ln(5.17/4.77) = 0.08 < ½ ln 1.25 = 0.11 in (7, 0), but at
    // k = 6 (3.81 m) it is ln(4.21/3.81) = 0.1, and tangentially 0.6 m is 9° > 11.25°/...
    let off = [Vec2::new(0.0, 0.9), Vec2::zeros()];
    let s = FlightSpec {
        offsets: &off,
        ..spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest)
    };
    let r = check_flight(&l, &s);
    let c = r.get("initial_offsets").expect("check");
    assert!(!c.holds, "{c:?}");
    let off = [Vec2::new(0.0, 0.05), Vec2::zeros()];
    let s = FlightSpec {
        offsets: &off,
        ..spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest)
    };
    let r = check_flight(&l, &s);
    let c = r.get("initial_offsets").expect("check");
    assert!(c.holds, "{c:?}");
}

#[test]
fn a_tracking_error_margin_widens_the_bounds_of_the_motion_checks() {
    let q = LogPolarQuantizer::new(1.25, 16).expect("q");
    let t = [Cell::new(7, 0); 3];
    let l = lattice(q, &t, (-1, 1), (-1, 1));
    let plain = check_flight(
        &l,
        &spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest),
    );
    assert!(plain.holds(), "{plain:?}");
    assert!(plain.get("vehicle_tracking").is_none());
    let closest = plain.min_consecutive_m;
    // A margin just below the room left to d_min keeps the verdict, one just above breaks it.
    for (e, holds) in [(closest - 2.0 - 0.01, true), (closest - 2.0 + 0.01, false)] {
        let s = FlightSpec {
            tracking_error_m: e,
            ..spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest)
        };
        let r = check_flight(&l, &s);
        assert!(r.get("vehicle_tracking").expect("check").holds);
        assert_eq!(
            r.get("motion_consecutive").expect("check").holds,
            holds,
            "e = {e}: {r:?}"
        );
        assert_eq!(
            r.min_consecutive_m, closest,
            "the commanded distances are the same"
        );
        // Drones k links apart may be k e closer: the bound drops by at least 2 e here.
        let (bp, br) = (
            plain.min_any_lower_bound_m.expect("bound"),
            r.min_any_lower_bound_m.expect("bound"),
        );
        assert!(br <= bp - 2.0 * e + 1e-9, "{bp} -> {br}");
        assert!(br >= bp - 3.0 * e - 1e-9, "{bp} -> {br}");
    }
    // A dynamic vehicle without a margin: nothing bounds its flown path, no guarantee.
    let untracked = FlightSpec {
        tracks_exactly: false,
        ..spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest)
    };
    let r = check_flight(&l, &untracked);
    let c = r.get("vehicle_tracking").expect("check");
    assert!(
        !c.holds
            && !r.holds()
            && c.reason
                .as_deref()
                .is_some_and(|m| m.contains("tracking_error_m")),
        "{c:?}"
    );
    // With a margin that fits, the same dynamic vehicle is decided as above.
    let tracked = FlightSpec {
        tracks_exactly: false,
        tracking_error_m: closest - 2.0 - 0.01,
        ..spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest)
    };
    assert!(check_flight(&l, &tracked).holds());
    let s = FlightSpec {
        tracking_error_m: 9.5,
        ..spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest)
    };
    let r = check_flight(&l, &s);
    let c = r.get("vehicle_tracking").expect("check");
    assert!(
        !c.holds
            && c.reason
                .as_deref()
                .is_some_and(|m| m.contains("tracking_error_m")),
        "{c:?}"
    );
}
