//! Tests of the flight bench: its rounds against a launched world, and how the schedules compare.

use super::*;
use crate::bench::instance::ScenarioSource;
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, RoundReport};
use swarm_runtime::motion::PathKind;
use swarm_runtime::world::{Flight, World};

/// What an exact-perception agent `m` reports after its move with `partner`
/// (`move_from = "cell"`).
fn report(
    w: &World,
    law: &controller::GossipLaw,
    targets: &[Cell],
    m: usize,
    partner: usize,
) -> RoundReport {
    let q = law.quantizer;
    let cell = |i: usize| {
        let y = w.y(i);
        q.cell_of_cartesian(y.x, y.y).expect("cell")
    };
    let (mine, theirs) = (cell(m), cell(partner));
    let new = law.one(mine, theirs, targets[m - 1], targets[partner - 1]);
    let v = |c: Cell| {
        let (x, y) = q.cartesian(c);
        Vec2::new(x, y)
    };
    RoundReport {
        round: 1,
        agent: m as u32,
        estimate: Estimate::Seen(w.y(m).into()),
        cell: Some(mine).into(),
        action: Action::Moved {
            to: new.into(),
            by: (v(new) - v(mine)).into(),
        },
    }
}

#[test]
fn the_flight_time_is_the_launched_worlds_round_for_round() -> anyhow::Result<()> {
    let source = ScenarioSource::load(None)?;
    let inst = Instance::new(&source, 10)?;
    // `async` has no rounds (and the launched runtime's stop-gap draws it as sequential).
    for schedule in [Schedule::Sequential, Schedule::Parallel] {
        let seed = controller::trial_seed(3, 0);
        let mine = flight_trial(&inst, schedule, seed, 1_000_000);
        assert!(mine.converged);
        // The same trial in the launched runtime's world, with exact agents' reports.
        let s = &inst.scenario;
        let q = s.quantizer;
        let cells = inst.draw(Variant::Inside, seed).to_cells(&q, &inst.targets);
        let y: Vec<Vec2> = cells
            .iter()
            .map(|c| {
                let (x, y) = q.cartesian(*c);
                Vec2::new(x, y)
            })
            .collect();
        let law = s.law();
        let mut w = World::new(
            Vec2::zeros(),
            &y,
            cells,
            inst.targets.clone(),
            law,
            Flight {
                d_min: s.safety.d_min,
                d_max: s.safety.d_max,
                path: PathKind::Straight,
                max_speed: s.swarm.speed_mps,
                geofence_m: s.safety.geofence_m,
            },
        );
        let mut sched = Scheduler::new(seed, 10);
        let (mut steps, mut rounds) = (0u64, 0u64);
        while !w.converged() {
            let set = sched.next_set(schedule);
            let reports: Vec<RoundReport> = set
                .iter()
                .flat_map(|&lo| {
                    let i = lo as usize;
                    [
                        report(&w, &law, &inst.targets, i, i + 1),
                        report(&w, &law, &inst.targets, i + 1, i),
                    ]
                })
                .collect();
            let refs: Vec<&RoundReport> = reports.iter().collect();
            let los: Vec<usize> = set.iter().map(|&l| l as usize).collect();
            w.apply_set(rounds + 1, &los, &refs)?;
            steps += set.len() as u64;
            rounds += 1;
        }
        assert_eq!((steps, rounds), (mine.steps, mine.rounds), "{schedule}");
        assert!(
            (w.sim_time_s() - mine.flight_s).abs() < 1e-9 * mine.flight_s.max(1.0),
            "{schedule}: world {} s, bench {} s",
            w.sim_time_s(),
            mine.flight_s
        );
    }
    Ok(())
}

#[test]
fn parallel_flies_less_than_sequential_and_the_factor_grows_with_n() -> anyhow::Result<()> {
    let source = ScenarioSource::load(None)?;
    let mut rows = Vec::new();
    for n in [8, 32] {
        let inst = Instance::new(&source, n)?;
        for schedule in Schedule::ALL {
            rows.push(flight_row(&inst, schedule, 4, 7, 100_000_000));
        }
    }
    assert!(rows.iter().all(|r| r.converged == r.trials), "{rows:?}");
    let f = flight_factors(&rows);
    assert_eq!(f.len(), 2);
    // At N = 8 (7 pairs, sets of 2 or 3) the two fly about as long (0.99x over these
    // trials); at N = 32 parallel flies several times less.
    assert!(f[1].1 > 2.0 && f[1].1 > f[0].1, "factors {f:?}");
    let table = flight_table(&rows, &flight_fits(&rows));
    assert!(table.contains("fitted slope (parallel)"), "{table}");
    Ok(())
}

/// Mean and standard error of `f` over trials `0..k` of `inst` under `schedule`.
fn mean_se(
    inst: &Instance,
    schedule: Schedule,
    k: usize,
    f: fn(&FlightTrial) -> f64,
) -> (f64, f64) {
    let xs: Vec<f64> = (0..k)
        .into_par_iter()
        .map(|t| {
            let r = flight_trial(inst, schedule, controller::trial_seed(11, t), u64::MAX);
            assert!(r.converged);
            f(&r)
        })
        .collect();
    let m = xs.iter().sum::<f64>() / k as f64;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (k as f64 - 1.0);
    (m, (v / k as f64).sqrt())
}

/// The default scenario with `[run] tick_hz = tick`, rescaled to `n` followers.
fn with_tick(tick: f64, n: usize) -> anyhow::Result<Instance> {
    let text = swarm_scenario::DEFAULT_SCENARIO_TOML
        .replace("[run]\n", &format!("[run]\ntick_hz = {tick}\n"));
    let dir = tempfile::tempdir()?;
    let p = dir.path().join("scenario.toml");
    std::fs::write(&p, text)?;
    let inst = Instance::new(&ScenarioSource::load(Some(&p))?, n)?;
    assert_eq!(inst.scenario.run.tick_hz, tick);
    Ok(inst)
}

#[test]
fn async_flies_less_than_sequential_from_n_16_and_contention_adds_idle_gossips()
-> anyhow::Result<()> {
    // Measured over 256 trials (debug build, seed 11, default tick_hz = 2): at N = 16
    // sequential flies 177 ± 5 s in 1167 ± 35 steps (526 that change a cell), async 123 ±
    // 4 s in 2405 ± 80 steps (721 changing); at N = 32 sequential 986 ± 24 s, 10049 steps
    // (3077 changing), async 436 ± 13 s, 20392 steps (3710 changing). Async flies less (the
    // factor 1.45x and 2.26x, > 1.15 with 64 trials: more than 3 standard errors of the
    // ratio), but it takes about twice as many gossips: a pair next to a moving pair is held
    // and its ticks are dropped, while pairs already in agreement (which hold no one: their
    // gossip moves nothing and lasts 0 s) keep gossiping at the full rate. So the chain of
    // pairs is not the uniform one: the steps ratio is 2.0x (band 1.5-2.6 with 64 trials)
    // and the changing updates 1.2-1.4x (band 1.05-1.6).
    for n in [16, 32] {
        let inst = with_tick(2.0, n)?;
        let k = 64;
        let seq = mean_se(&inst, Schedule::Sequential, k, |r| r.flight_s);
        let asy = mean_se(&inst, Schedule::Async, k, |r| r.flight_s);
        assert!(
            seq.0 / asy.0 > 1.15,
            "N = {n}: sequential {seq:?} s, async {asy:?} s"
        );
        let steps = mean_se(&inst, Schedule::Async, k, |r| r.steps as f64).0
            / mean_se(&inst, Schedule::Sequential, k, |r| r.steps as f64).0;
        assert!((1.5..2.6).contains(&steps), "N = {n}: steps ratio {steps}");
        let moves = mean_se(&inst, Schedule::Async, k, |r| r.moves as f64).0
            / mean_se(&inst, Schedule::Sequential, k, |r| r.moves as f64).0;
        assert!(
            (1.05..1.6).contains(&moves),
            "N = {n}: changing updates ratio {moves}"
        );
    }
    Ok(())
}

#[test]
fn without_contention_async_takes_the_sequential_number_of_steps() -> anyhow::Result<()> {
    // tick_hz = 0.01: a gossip lasts ~0.1 s, so λd ≈ 1e-3 and almost no tick is dropped;
    // then the pairs are the sequential schedule's (controller::asynchronous tests) and so
    // is the distribution of the steps. The two means (independent pair sequences, the same
    // initial states) must agree within 4.5 standard errors of their difference (at N = 8
    // with 2000 trials that is about 8 % of the mean; measured at N = 16 with 256 trials:
    // 1167 ± 34 async against 1167 ± 35 sequential).
    let inst = with_tick(0.01, 8)?;
    let k = 2000;
    let seq = mean_se(&inst, Schedule::Sequential, k, |r| r.steps as f64);
    let asy = mean_se(&inst, Schedule::Async, k, |r| r.steps as f64);
    let tol = 4.5 * (seq.1.powi(2) + asy.1.powi(2)).sqrt();
    assert!(
        (seq.0 - asy.0).abs() < tol,
        "sequential {seq:?}, async {asy:?}, tolerance {tol}"
    );
    assert!(tol < 0.1 * seq.0, "{tol} {seq:?}");
    let dropped = mean_se(&inst, Schedule::Async, 200, |r| r.contention as f64).0
        / mean_se(&inst, Schedule::Async, 200, |r| r.steps as f64).0;
    assert!(dropped < 0.01, "dropped ticks per gossip {dropped}");
    Ok(())
}

#[test]
fn every_schedule_runs_a_swarm_of_1024() -> anyhow::Result<()> {
    let source = ScenarioSource::load(None)?;
    let inst = Instance::new(&source, 1024)?;
    for schedule in Schedule::ALL {
        let row = flight_row(&inst, schedule, 2, 7, 20_000);
        assert_eq!(row.n, 1024);
        // 20 000 steps are far from convergence (~4e8): the budget ends every trial, a
        // parallel round may cross it by its set.
        assert_eq!(row.converged, 0, "{row:?}");
        assert!(
            row.mean_steps >= 20_000.0 && row.mean_steps < 20_400.0,
            "{row:?}"
        );
        assert!(
            row.mean_flight_s > 0.0 && row.mean_flight_s.is_finite(),
            "{row:?}"
        );
        assert_eq!(
            row.mean_contention > 0.0,
            schedule == Schedule::Async,
            "{row:?}"
        );
    }
    Ok(())
}
