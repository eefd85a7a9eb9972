//! The verifier's tests.

use super::*;
use crate::quantizer::{AngleUpdate, Omega};
use crate::schedule::Schedule;
use crate::theorems::{CheckInput, Verdict, check};

fn problem<'a>(
    targets: &'a [Cell],
    q: LogPolarQuantizer,
    update: AngleUpdate,
    initial: Vec<ZState>,
) -> VerifyProblem<'a> {
    VerifyProblem {
        system: ZSystem::new(Omega::new(0.6).expect("valid"), update, q.sectors()),
        quantizer: q,
        d_min: 2.0,
        d_max: 20.0,
        targets,
        initial,
        max_states: DEFAULT_MAX_STATES,
        schedule: Default::default(),
        motion: None,
    }
}

#[test]
fn the_issue_chord_is_an_unsafe_motion_for_straight_paths_and_safe_for_log_polar()
-> Result<(), Box<dyn std::error::Error>> {
    // Targets (7, 0) x3 at a = 1.25, M = 16, z_r = (-3, -2, 5), z_θ = (13, 3, 0): every
    // reachable cell is safe, but a straight chord passes 1.906 m from its predecessor.
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 3];
    let s = ZState {
        radial: vec![-3, -2, 5],
        angular: vec![13, 3, 0],
    };
    let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
    let cells_only = verify(&p)?;
    assert!(cells_only.safe && cells_only.motion.is_none());
    for (path, safe) in [(PathKind::Straight, false), (PathKind::LogPolar, true)] {
        p.motion = Some(VerifyMotion {
            path,
            offsets: &[],
            stop_at_first_unsafe: false,
        });
        let r = verify(&p)?;
        let m = r.motion.as_ref().ok_or("motion findings")?;
        assert_eq!(r.safe, safe, "{path:?}: {m:?}");
        assert_eq!(m.unsafe_states > 0, !safe);
        if !safe {
            assert!(m.closest_consecutive_m < 1.907, "{m:?}");
        } else {
            assert!(m.closest_consecutive_m > 2.0, "{m:?}");
        }
    }
    Ok(())
}

#[test]
fn two_followers_one_step_apart_need_exactly_one_step() -> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 2];
    let s = ZState {
        radial: vec![2, -2],
        angular: vec![0, 0],
    };
    let r = verify(&problem(&t, q, AngleUpdate::ShortestArc, vec![s]))?;
    assert!(r.converges && r.safe);
    assert_eq!(r.expected_steps, Some(1.0));
    Ok(())
}

#[test]
fn three_followers_expected_steps_match_a_hand_computation()
-> Result<(), Box<dyn std::error::Error>> {
    // z = (1, -1, 0): pair 0 -> (0, 0, 0) done; pair 1 -> (1, 0, -1).
    // From (1, 0, -1): pair 0 -> (0, 1, -1), pair 1 -> (1, -1, 0); both distance-1 swaps.
    // By symmetry every non-target state with one +1 and one -1 has E = 2 if adjacent
    // (+1 next to -1: one pair of two finishes) ... computed: E(adjacent) = 2, E(apart) = 3.
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 3];
    let adjacent = ZState {
        radial: vec![1, -1, 0],
        angular: vec![0, 0, 0],
    };
    let apart = ZState {
        radial: vec![1, 0, -1],
        angular: vec![0, 0, 0],
    };
    let r = verify(&problem(
        &t,
        q,
        AngleUpdate::ShortestArc,
        vec![adjacent, apart],
    ))?;
    let e: Vec<f64> = r
        .per_initial
        .iter()
        .map(|v| v.expected_steps.unwrap_or(f64::NAN))
        .collect();
    // E_adj = 1 + ½·0 + ½·E_apart; E_apart = 1 + ½ E_adj' + ½ E_adj'' (both adjacent)
    // => E_apart = 1 + E_adj, E_adj = 1 + ½(1 + E_adj) => E_adj = 3, E_apart = 4.
    assert!((e[0] - 3.0).abs() < 1e-9, "{e:?}");
    assert!((e[1] - 4.0).abs() < 1e-9, "{e:?}");
    Ok(())
}

#[test]
fn the_swarm_takes_longer_than_either_coordinate_alone() -> Result<(), Box<dyn std::error::Error>> {
    // Radial (1, -1, 0) alone and angular (0, 1, 7) ≡ (0, 1, -1) alone both need E = 3
    // steps (the hand computation above); together the swarm needs E[max(T_r, T_θ)], which
    // is more than max(E[T_r], E[T_θ]) = 3: why Theorem 3 needs the sum of the two bounds.
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 3];
    let state = |radial: Vec<i64>, angular: Vec<u32>| ZState { radial, angular };
    let r = verify(&problem(
        &t,
        q,
        AngleUpdate::ShortestArc,
        vec![
            state(vec![1, -1, 0], vec![0, 0, 0]),
            state(vec![0, 0, 0], vec![0, 1, 7]),
            state(vec![1, -1, 0], vec![0, 1, 7]),
        ],
    ))?;
    let e: Vec<f64> = r
        .per_initial
        .iter()
        .map(|v| v.expected_steps.unwrap_or(f64::NAN))
        .collect();
    assert!(
        (e[0] - 3.0).abs() < 1e-9 && (e[1] - 3.0).abs() < 1e-9,
        "{e:?}"
    );
    assert!(e[2] > e[0].max(e[1]) + 0.5, "{e:?}");
    assert!(e[2] <= e[0] + e[1] + 1e-9, "{e:?}");
    eprintln!(
        "E[T_r] = {}, E[T_θ] = {}, E[max(T_r, T_θ)] = {}",
        e[0], e[1], e[2]
    );
    Ok(())
}

#[test]
fn the_angular_counterexample_does_not_converge_under_paper()
-> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 2];
    let s = ZState {
        radial: vec![0, 0],
        angular: vec![1, 7],
    };
    let r = verify(&problem(&t, q, AngleUpdate::Paper, vec![s.clone()]))?;
    assert!(!r.converges);
    assert!(!r.target_reachable);
    assert_eq!(r.expected_steps, None);
    let r = verify(&problem(&t, q, AngleUpdate::ShortestArc, vec![s]))?;
    assert!(r.converges);
    Ok(())
}

#[test]
fn an_oversized_state_space_is_refused_with_a_clear_message()
-> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 4];
    let mut p = problem(&t, q, AngleUpdate::ShortestArc, box_states(4, 3, 8, false));
    p.max_states = 1000;
    let e = verify(&p).expect_err("too many states");
    assert!(matches!(e, VerifyError::TooManyStates { limit: 1000, .. }));
    assert!(e.to_string().contains("limit of 1000 states"));
    Ok(())
}

/// What [`no_guaranteed_state_fails`] found in one box.
struct BoxFindings {
    guaranteed: usize,
    /// Guaranteed states with a non-zero radial and a non-zero angular offset.
    both_active: usize,
    /// Guaranteed states whose exact `E[T]` exceeds the paper's `B(max(Δ_r, Δ_θ))`.
    above_paper_bound: usize,
    /// Largest `E[T] / (B(Δ_r) + B(Δ_θ))` over the guaranteed states.
    worst_ratio: f64,
}

/// Runs the verifier over every state of a box and checks that every state the theorem
/// checks call `guaranteed` converges almost surely, stays safe, and needs in expectation
/// at most the proven Theorem 3 bound `B(Δ_r) + B(Δ_θ)` gossip steps to reach the target in
/// both coordinates (the verifier's absorbing state is `z = 0` in both).
fn no_guaranteed_state_fails(
    n: usize,
    m: u32,
    radial: i64,
    update: AngleUpdate,
    k_target: i32,
    d_min: f64,
    d_max: f64,
) -> Result<BoxFindings, Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, m)?;
    let targets: Vec<Cell> = (0..n)
        .map(|i| Cell::new(k_target + i as i32 % 2, (i as u32 * 3) % m))
        .collect();
    let states = box_states(n, radial, m, false);
    let mut p = problem(&targets, q, update, states);
    p.d_min = d_min;
    p.d_max = d_max;
    let report = verify(&p)?;
    let mut found = BoxFindings {
        guaranteed: 0,
        both_active: 0,
        above_paper_bound: 0,
        worst_ratio: 0.0,
    };
    for v in &report.per_initial {
        let cells = v.state.to_cells(&q, &targets);
        let c = check(&CheckInput {
            quantizer: q,
            omega: p.system.omega,
            update,
            d_min,
            d_max,
            targets: &targets,
            initial: &cells,
            snap_displacements_m: &[],
            flight: None,
        });
        if c.verdict == Verdict::Guaranteed {
            found.guaranteed += 1;
            assert!(
                v.converges,
                "guaranteed but does not converge: {:?}",
                v.state
            );
            assert!(v.safe, "guaranteed but unsafe: {:?}", v.state);
            let e = v.expected_steps.ok_or("guaranteed, finite E[T] expected")?;
            let t3 = &c.theorem3;
            assert!(
                e <= t3.proven_bound_steps + 1e-9,
                "state {:?}: exact E[T] {e} above the proven Theorem 3 bound B(Δ_r) + B(Δ_θ) = {} + {} = {}",
                v.state,
                t3.radial_bound_steps,
                t3.angular_bound_steps,
                t3.proven_bound_steps
            );
            found.both_active += usize::from(
                v.state.radial.iter().any(|&r| r != 0) && v.state.angular.iter().any(|&a| a != 0),
            );
            found.above_paper_bound += usize::from(e > t3.bound_steps + 1e-9);
            found.worst_ratio = found.worst_ratio.max(e / t3.proven_bound_steps);
        }
    }
    // Some states must be unsafe or stuck, else the box tests nothing.
    assert!(report.unsafe_states > 0 || report.stuck_states > 0);
    Ok(found)
}

#[test]
fn no_guaranteed_state_of_small_boxes_fails_to_converge_to_stay_safe_or_to_meet_theorem3()
-> Result<(), Box<dyn std::error::Error>> {
    // I(2) = 3, I(20) = 13 for a = 1.25; targets at k = 5, 6 put the box edges outside S_0.
    for (n, m, update) in [
        (2, 8, AngleUpdate::ShortestArc),
        (2, 8, AngleUpdate::Paper),
        (3, 8, AngleUpdate::ShortestArc),
        (3, 6, AngleUpdate::Paper),
        (4, 4, AngleUpdate::ShortestArc),
        (4, 3, AngleUpdate::Paper),
    ] {
        let f = no_guaranteed_state_fails(n, m, 3, update, 5, 2.0, 20.0)?;
        assert!(
            f.guaranteed > 0,
            "no guaranteed state in the box n={n} m={m} {update}"
        );
        // Under shortest-arc with M > 4 (a lift window of 2 fits below M/2) the box holds
        // guaranteed states moving in both coordinates.
        if update == AngleUpdate::ShortestArc && m > 4 {
            assert!(
                f.both_active > 0,
                "n={n} m={m}: no state with both coordinates active"
            );
        }
        // The paper's single-span bound is not proven for the swarm, but on these boxes it is
        // never exceeded either (the boxes are far from the worst case): recorded, not assumed.
        assert_eq!(f.above_paper_bound, 0, "n={n} m={m} {update}");
        eprintln!(
            "n={n} M={m} {update}: {} guaranteed ({} both coordinates active), E[T] at most {:.4} of B(Δ_r) + B(Δ_θ), {} above the paper's B(max)",
            f.guaranteed, f.both_active, f.worst_ratio, f.above_paper_bound
        );
    }
    Ok(())
}

#[test]
fn parallel_equals_sequential_below_five_followers_and_draws_two_pairs_at_five()
-> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    // Four followers: three pairs, no two of them three apart: one pair per round.
    let t = [Cell::new(7, 0); 4];
    let s = ZState {
        radial: vec![3, -1, -2, 0],
        angular: vec![1, 0, 7, 0],
    };
    let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
    let seq = verify(&p)?;
    p.schedule = Schedule::Parallel;
    let par = verify(&p)?;
    assert_eq!(par.states, seq.states);
    let (es, ep) = (
        seq.expected_steps.ok_or("finite")?,
        par.expected_steps.ok_or("finite")?,
    );
    assert!((es - ep).abs() < 1e-9, "{es} vs {ep}");
    assert_eq!(par.expected_rounds, par.expected_steps);
    assert_eq!(seq.expected_rounds, None);
    // Five followers, radial errors (2, -2, 0, 0, 0): the set {0, 3} (probability 1/2)
    // settles pair 0 at once; {1} and {2} (1/4 each) are single steps.
    let t = [Cell::new(7, 0); 5];
    let s = ZState {
        radial: vec![2, -2, 0, 0, 0],
        angular: vec![0; 5],
    };
    let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s]);
    p.schedule = Schedule::Parallel;
    let par = verify(&p)?;
    assert_eq!(par.transitions, par.states * 3, "three sets per state");
    assert!(par.converges && par.safe);
    Ok(())
}

#[test]
fn the_parallel_verifier_agrees_with_the_parallel_simulator()
-> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 6];
    let s = ZState {
        radial: vec![2, -1, -2, 0, 2, -1],
        angular: vec![1, 0, 0, 7, 0, 0],
    };
    let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
    p.schedule = Schedule::Parallel;
    let exact = verify(&p)?;
    let (steps, rounds) = (
        exact.expected_steps.ok_or("finite steps")?,
        exact.expected_rounds.ok_or("finite rounds")?,
    );
    assert!(
        rounds < steps,
        "a parallel round updates more than one pair on average"
    );
    let k = 20_000;
    let sim = crate::simulate::Simulator::new(p.system, &s, 10_000_000)?
        .with_schedule(Schedule::Parallel)
        .simulate(k, 99);
    assert_eq!(sim.target, k);
    let rs: Vec<f64> = sim
        .trials
        .iter()
        .map(|t| t.rounds.unwrap_or(0) as f64)
        .collect();
    let mean_r = rs.iter().sum::<f64>() / k as f64;
    let sd_r = (rs.iter().map(|r| (r - mean_r).powi(2)).sum::<f64>() / (k as f64 - 1.0)).sqrt();
    // 5 standard errors: a false failure has probability below 1e-6.
    let tol_s = 5.0 * sim.std_steps / (k as f64).sqrt();
    let tol_r = 5.0 * sd_r / (k as f64).sqrt();
    assert!(
        (sim.mean_steps - steps).abs() <= tol_s,
        "steps {} vs exact {steps} ± {tol_s}",
        sim.mean_steps
    );
    assert!(
        (mean_r - rounds).abs() <= tol_r,
        "rounds {mean_r} vs exact {rounds} ± {tol_r}"
    );
    Ok(())
}

#[test]
fn on_small_boxes_parallel_converges_and_stays_safe_wherever_sequential_does()
-> Result<(), Box<dyn std::error::Error>> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    for n in [5usize, 6] {
        let t: Vec<Cell> = (0..n).map(|i| Cell::new(6 + i as i32 % 2, 0)).collect();
        let states = box_states(n, 2, 8, true);
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, states);
        p.d_min = 2.0;
        p.d_max = 7.0;
        let seq = verify(&p)?;
        p.schedule = Schedule::Parallel;
        let par = verify(&p)?;
        assert!(
            seq.unsafe_states > 0 && seq.stuck_states > 0,
            "the box tests nothing"
        );
        let mut both = 0;
        for (a, b) in seq.per_initial.iter().zip(&par.per_initial) {
            assert_eq!(a.converges, b.converges, "n={n} {:?}", a.state);
            // Every parallel round is a sequence of sequential steps: what parallel reaches,
            // sequential reaches too.
            assert!(
                b.safe || !a.safe,
                "n={n} {:?}: unsafe only under parallel",
                a.state
            );
            both += usize::from(a.converges && a.safe);
        }
        assert!(par.states <= seq.states);
        assert!(both > 0);
    }
    Ok(())
}
