//! `swarm bench [SCENARIO.toml] --n 2,4,8,... [--trials K] [--mode simulate|launch|both]
//! [--seed S] [--out DIR]`: gossip steps to convergence against the swarm size `N`, beside
//! Theorem 3's bound, the verifier's exact expectation (small `N`) and the fitted growth
//! exponent. Writes `bench.csv`, `bench.json`, `bench.png` and `bench.svg` into `--out`.
//!
//! Exit code 0 after a run (whatever the outcomes), 2 on bad input or a failed launch.

use super::CommandResult;
use anyhow::Context;
use indicatif::ProgressBar;
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use swarm_scenario::{PerceptionModel, Scenario};
use swarm_studies::bench::exact::{Exact, ExactError, exact_inside};
use swarm_studies::bench::instance::{Instance, ScenarioSource, Variant};
use swarm_studies::bench::launch::{LaunchSettings, launch_row};
use swarm_studies::bench::plot::plot;
use swarm_studies::bench::report::{Mode, Row, fits, table_text, write_csv, write_json};
use swarm_studies::bench::simulate::{budget, simulate_row};

/// Which modes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// The in-process simulator (up to N = 10000).
    Simulate,
    /// Real launched swarms (N <= --launch-max-n).
    Launch,
    /// Both, on the same trial seeds.
    Both,
}

/// Which initial-state distributions run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VariantArg {
    /// Inside Theorems 1 and 2.
    Inside,
    /// Outside them (N <= --outside-max-n).
    Outside,
    /// Both.
    Both,
}

/// Arguments of `swarm bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Scenario file (TOML) giving the shape, quantizer and safety set; the embedded default
    /// scenario when omitted.
    pub scenario: Option<PathBuf>,
    /// Override a scenario key before validation, e.g. `--set swarm.followers=12` or
    /// `--set run.schedule=parallel` (repeatable; recorded in the output).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Swarm sizes (followers), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "2,3,4,8,16,32,64,128,256,512,1024"
    )]
    pub n: Vec<usize>,
    /// Trials per size of the simulator (32 keeps the default run under 10 minutes on two
    /// busy cores: N = 1024 costs about 4.4e8 steps per trial).
    #[arg(long, default_value_t = 32)]
    pub trials: usize,
    /// simulate, launch or both.
    #[arg(long, value_enum, default_value_t = ModeArg::Simulate)]
    pub mode: ModeArg,
    /// The seed every trial derives from [default: the scenario's `seed`].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder.
    #[arg(long, default_value = "bench-results")]
    pub out: PathBuf,
    /// inside, outside or both.
    #[arg(long, value_enum, default_value_t = VariantArg::Both)]
    pub variant: VariantArg,
    /// Largest N of the `outside` rows (their equilibrium detection costs O(N) per step).
    #[arg(long, default_value_t = 64)]
    pub outside_max_n: usize,
    /// Step budget per trial as a multiple of Theorem 3's bound.
    #[arg(long, default_value_t = 1.0)]
    pub budget_factor: f64,
    /// Cap on the step budget per trial.
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Most initial states for the exact expectation (0: none).
    #[arg(long, default_value_t = 200_000)]
    pub exact_max_states: usize,
    /// Simulator threads [default: all cores].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Largest N of the launched rows.
    #[arg(long, default_value_t = 64)]
    pub launch_max_n: usize,
    /// Launched trials per size (the first trial seeds of the simulate rows).
    #[arg(long, default_value_t = 3)]
    pub launch_trials: usize,
    /// Perception model of the launched swarms [default: the scenario's].
    #[arg(long, value_parser = ["exact", "contract", "lognormal", "empirical", "vision"])]
    pub perception: Option<String>,
    /// Most rounds of one launched run.
    #[arg(long, default_value_t = 200_000)]
    pub launch_max_rounds: u64,
    /// The `agent` binary [default: next to `swarm`].
    #[arg(long)]
    pub agent_bin: Option<PathBuf>,
    /// How long launched agents may take to start, milliseconds [default: as `swarm launch`:
    /// 30000, and 500 more per follower beyond 64].
    #[arg(long)]
    pub startup_timeout_ms: Option<u64>,
    /// Instead of the step study: flight time to converge (simulated seconds in the air) and
    /// gossip steps against N for these schedules, comma-separated
    /// (`sequential,parallel,async`),
    /// `--trials` trials per size from the `inside` distribution; writes `flight.csv`,
    /// `flight.json`, `flight.png` and `flight.svg`.
    #[arg(long, value_delimiter = ',', value_name = "SCHEDULES", value_parser = super::cli::schedule())]
    pub schedule: Vec<controller::Schedule>,
    /// Instead of the step study: the guarantees under wind. Launches (in-process, the
    /// runtime's world) of the scenario with quadrotor drones in Dryden wind of these mean
    /// strengths at 6 m (m/s, comma-separated), `--trials` per (wind, gain), only of scenarios
    /// `check` calls guaranteed; writes `wind.csv`, `wind.json`, `wind.png` and `wind.svg` and
    /// prints the table with the calibrated `vehicle.tracking_error_m` margin.
    #[arg(long, value_delimiter = ',', value_name = "M_PER_S")]
    pub wind: Vec<f64>,
    /// With `--wind`: the position loop's natural frequencies `ω_n` to sweep (rad/s,
    /// comma-separated; the damping ratio is the scenario's).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "RAD_PER_S",
        default_value = "2"
    )]
    pub gains: Vec<f64>,
    /// With `--wind`: most rounds of one launch.
    #[arg(long, default_value_t = 2000)]
    pub wind_max_rounds: u64,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

fn parse_perception(s: &str) -> anyhow::Result<PerceptionModel> {
    PerceptionModel::from_name(s).ok_or_else(|| {
        anyhow::anyhow!(
            "--perception {s:?}: expected exact, contract, lognormal, empirical or vision"
        )
    })
}

struct Plan {
    inst: Instance,
    rows: Vec<(Mode, Variant, usize)>,
}

/// Runs `swarm bench`.
pub fn run(args: &BenchArgs) -> CommandResult {
    let started = Instant::now();
    let source = ScenarioSource::load_with(args.scenario.as_deref(), &args.set)?;
    let seed = args.seed.unwrap_or(source.base.seed);
    let sizes = checked_sizes(args)?;
    if !args.wind.is_empty() {
        let wind = super::bench_wind::WindArgs {
            scenario: args.scenario.as_deref(),
            set: &args.set,
            wind: args.wind.clone(),
            gains: args.gains.clone(),
            trials: args.trials,
            wind_max_rounds: args.wind_max_rounds,
            out: &args.out,
            pool: worker_pool(args.threads)?,
        };
        return super::bench_wind::run_wind(&wind, seed, started);
    }
    if !args.schedule.is_empty() {
        return run_flight(args, &source, seed, &sizes, started);
    }
    if !(args.budget_factor.is_finite() && args.budget_factor > 0.0) {
        anyhow::bail!(
            "--budget-factor {}: expected a finite number > 0",
            args.budget_factor
        );
    }
    let simulate = matches!(args.mode, ModeArg::Simulate | ModeArg::Both);
    let launching = matches!(args.mode, ModeArg::Launch | ModeArg::Both);
    let perception = args
        .perception
        .as_deref()
        .map(parse_perception)
        .transpose()?;
    if launching {
        check_launch_args(args, &sizes, simulate)?;
    }
    let agent_bin = agent_binary(args, launching)?;
    let variants: Vec<Variant> = match args.variant {
        VariantArg::Inside => vec![Variant::Inside],
        VariantArg::Outside => vec![Variant::Outside],
        VariantArg::Both => vec![Variant::Inside, Variant::Outside],
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let plans = plan(args, &source, &sizes, &variants, simulate, launching)?;
    let total: u64 = plans
        .iter()
        .flat_map(|p| p.rows.iter().map(|r| r.2 as u64))
        .sum();

    if launching && let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
        tracing::warn!(error = %e, "cannot install the Ctrl-C handler");
    }
    let pool = worker_pool(args.threads)?;
    let threads = pool.current_num_threads();
    let bar = progress_bar(total)?;
    let settings = LaunchSettings {
        perception,
        agent_bin,
        out_dir: args.out.join("launch"),
        max_rounds: args.launch_max_rounds,
        startup_timeout: args.startup_timeout_ms.map(Duration::from_millis),
        stop_grace: Duration::from_millis(2000),
    };
    let rows = run_plans(args, &plans, seed, &pool, &bar, &settings)?;
    bar.finish_and_clear();
    write_report(args, &source, seed, &sizes, &rows, threads, started)
}

/// `--n` sorted and deduplicated, each size in `2..=MAX_FOLLOWERS`; and `--trials` at least 1.
fn checked_sizes(args: &BenchArgs) -> anyhow::Result<Vec<usize>> {
    let mut sizes = args.n.clone();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() {
        anyhow::bail!("--n: expected at least one swarm size");
    }
    for &n in &sizes {
        if !(2..=Scenario::MAX_FOLLOWERS).contains(&n) {
            anyhow::bail!(
                "--n {n}: expected swarm sizes in 2..={}",
                Scenario::MAX_FOLLOWERS
            );
        }
    }
    if args.trials == 0 {
        anyhow::bail!("--trials 0: expected at least one trial");
    }
    Ok(sizes)
}

/// The launched rows' arguments: at least one trial, at most a host's followers, and some size
/// in `--n` small enough to launch.
fn check_launch_args(args: &BenchArgs, sizes: &[usize], simulate: bool) -> anyhow::Result<()> {
    if args.launch_trials == 0 {
        anyhow::bail!("--launch-trials 0: expected at least one trial");
    }
    if args.launch_max_n > swarm_protocol::topics::MAX_FOLLOWERS {
        anyhow::bail!(
            "--launch-max-n {}: a launched swarm has at most {} followers on one host",
            args.launch_max_n,
            swarm_protocol::topics::MAX_FOLLOWERS
        );
    }
    if !sizes.iter().any(|&n| n <= args.launch_max_n) {
        anyhow::bail!(
            "--mode {}: no size in --n is at most --launch-max-n {}",
            if simulate { "both" } else { "launch" },
            args.launch_max_n
        );
    }
    Ok(())
}

/// `--agent-bin`, or the `agent` next to `swarm`; it must exist when `launching`.
fn agent_binary(args: &BenchArgs, launching: bool) -> anyhow::Result<PathBuf> {
    let agent_bin = match &args.agent_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .context("cannot locate the swarm binary")?
            .with_file_name("agent"),
    };
    if launching && !agent_bin.exists() {
        anyhow::bail!(
            "the agent binary {} does not exist (build it: cargo build --bins, or pass --agent-bin)",
            agent_bin.display()
        );
    }
    Ok(agent_bin)
}

/// The plan: every (mode, variant, N) row and its trial count.
fn plan(
    args: &BenchArgs,
    source: &ScenarioSource,
    sizes: &[usize],
    variants: &[Variant],
    simulate: bool,
    launching: bool,
) -> anyhow::Result<Vec<Plan>> {
    let mut plans = Vec::new();
    for &n in sizes {
        let inst = Instance::new(source, n)
            .with_context(|| format!("building the instance with {n} followers"))?;
        let mut rows = Vec::new();
        for &v in variants {
            if v == Variant::Outside && n > args.outside_max_n {
                continue;
            }
            if simulate {
                rows.push((Mode::Simulate, v, args.trials));
            }
            if launching && n <= args.launch_max_n {
                rows.push((Mode::Launch, v, args.launch_trials));
            }
        }
        plans.push(Plan { inst, rows });
    }
    Ok(plans)
}

/// The simulator's threads: `--threads` of them (at least 1), or all cores.
fn worker_pool(threads: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 {
            anyhow::bail!("--threads 0: expected at least one thread");
        }
        builder = builder.num_threads(t);
    }
    builder.build().context("starting the worker threads")
}

/// A progress bar over `total` trials on stderr, with its ETA; hidden with `--quiet` or when
/// stderr is not a terminal.
fn progress_bar(total: u64) -> anyhow::Result<ProgressBar> {
    Ok(super::cli::progress(Some(total), "trials"))
}

/// Runs every planned row, in order, with the verifier's exact value (or why there is none)
/// on the inside rows and, on a launched row, the share of its trials that agree with the
/// simulator's.
fn run_plans(
    args: &BenchArgs,
    plans: &[Plan],
    seed: u64,
    pool: &rayon::ThreadPool,
    bar: &ProgressBar,
    settings: &LaunchSettings,
) -> anyhow::Result<Vec<Row>> {
    let mut rows: Vec<Row> = Vec::new();
    for plan in plans {
        let inst = &plan.inst;
        let n = inst.followers;
        let b = budget(inst, args.budget_factor, args.max_steps);
        let exact = exact_value(plan, args.exact_max_states, bar);
        for &(mode, variant, trials) in &plan.rows {
            if INTERRUPTED.load(Ordering::SeqCst) {
                anyhow::bail!("interrupted");
            }
            bar.set_message(format!("N = {n}, {} {}", mode.name(), variant.name()));
            let tick = || bar.inc(1);
            let mut row = match mode {
                Mode::Simulate => {
                    pool.install(|| simulate_row(inst, variant, trials, seed, b, &tick))?
                }
                Mode::Launch => launch_row(
                    inst,
                    variant,
                    trials,
                    seed,
                    b,
                    settings,
                    &INTERRUPTED,
                    &tick,
                )?,
            };
            match (&exact, variant) {
                (Ok(e), Variant::Inside) => row.set_exact(e.mean_steps),
                (Err(note), Variant::Inside) => row.exact_note = Some(note.clone()),
                (_, Variant::Outside) => {
                    row.exact_note =
                        Some("outside variant: the verifier gives E[T] to the target only".into())
                }
            }
            tracing::info!(
                mode = mode.name(),
                variant = variant.name(),
                followers = n,
                mean = row.stats.mean,
                bound = row.bound,
                "row done"
            );
            if mode == Mode::Launch
                && let Some(sim) = rows
                    .iter()
                    .find(|r| r.mode == Mode::Simulate && r.variant == variant && r.n == n)
            {
                let same = row
                    .trials
                    .iter()
                    .zip(&sim.trials)
                    .filter(|(l, s)| l.seed == s.seed && l.steps == s.steps)
                    .count();
                row.simulate_agree = Some(same as f64 / row.trials.len().max(1) as f64);
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

/// The verifier's exact expectation for a plan with an inside row, or why there is none.
fn exact_value(plan: &Plan, exact_max_states: usize, bar: &ProgressBar) -> Result<Exact, String> {
    let n = plan.inst.followers;
    if plan.rows.iter().any(|r| r.1 == Variant::Inside) {
        if exact_max_states == 0 {
            Err("exact values disabled (--exact-max-states 0)".to_string())
        } else {
            bar.set_message(format!("N = {n}: exact expectation"));
            match exact_inside(&plan.inst, exact_max_states) {
                Ok(e) => Ok(e),
                Err(e @ ExactError::TooLarge { .. }) => Err(e.to_string()),
                Err(e) => {
                    tracing::warn!(followers = n, error = %e, "no exact value");
                    Err(format!("{e:#}"))
                }
            }
        }
    } else {
        Err("outside variant: the verifier gives E[T] to the target only".into())
    }
}

/// Writes `bench.csv`, `bench.png`, `bench.svg` and `bench.json`, then prints the table and
/// the files written.
fn write_report(
    args: &BenchArgs,
    source: &ScenarioSource,
    seed: u64,
    sizes: &[usize],
    rows: &[Row],
    threads: usize,
    started: Instant,
) -> CommandResult {
    let fit = fits(rows);

    let csv = args.out.join("bench.csv");
    let json_path = args.out.join("bench.json");
    let png = args.out.join("bench.png");
    let svg = args.out.join("bench.svg");
    write_csv(&csv, rows)?;
    let s = &source.base;
    let title = format!(
        "{}: gossip steps to convergence vs N (a = {}, M = {}, ω = {}, {} trials/size, seed {seed})",
        s.name,
        s.quantizer.step_radius(),
        s.quantizer.sectors(),
        s.omega,
        args.trials
    );
    plot(&png, &svg, &title, rows, &fit)?;
    let elapsed = started.elapsed().as_secs_f64();
    let doc = json!({
        "seed": seed,
        "scenario": swarm_runtime::summary_scenario_json(s),
        "scenario_origin": source.origin(),
        "rule": {
            "formation": "the scenario re-read with swarm.followers = N (same shape, spacing, heading, quantizer, safety set); an explicit target list is repeated cyclically",
            "inside": "radial errors i.i.d. uniform on [-w, w] (w = min(-lo, hi) - 1 for S_0 = (lo, hi)) conditioned on sum 0; angular lifted errors i.i.d. uniform on [-v, v] (v = ceil(M/4) - 1; 0 for the paper update) conditioned on sum 0, mod M",
            "outside": "radial errors i.i.d. uniform on [-W, W] with W = hi - lo, angular errors i.i.d. uniform on 0..M",
            "trial_seed": "trial_seed(trial_seed(seed, 2N + variant), t) with variant inside = 0, outside = 1; the initial state is drawn from it on its own stream, the pairs from it",
            "budget": format!("{} x Theorem 3's bound{}", args.budget_factor, args.max_steps.map(|c| format!(", at most {c}")).unwrap_or_default()),
            "steps": "gossip steps until the target (or a closed set without it, or the budget); statistics over all trials",
            "p95": "nearest rank ceil(0.95 K)",
        },
        "args": {
            "n": sizes,
            "trials": args.trials,
            "mode": format!("{:?}", args.mode).to_lowercase(),
            "variant": format!("{:?}", args.variant).to_lowercase(),
            "outside_max_n": args.outside_max_n,
            "budget_factor": args.budget_factor,
            "max_steps": args.max_steps,
            "exact_max_states": args.exact_max_states,
            "launch_max_n": args.launch_max_n,
            "launch_trials": args.launch_trials,
            "perception": args.perception,
        },
        "threads": threads,
        "elapsed_s": elapsed,
        "fits": fit,
        "rows": rows,
        "files": { "csv": csv, "json": json_path, "png": png, "svg": svg },
    });
    write_json(&json_path, &doc)?;
    print!("{}", table_text(rows, &fit));
    println!(
        "\nwrote {}, {}, {}, {} ({elapsed:.1} s, {threads} threads, seed {seed})",
        csv.display(),
        json_path.display(),
        png.display(),
        svg.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `--schedule`: the flight-time study.
fn run_flight(
    args: &BenchArgs,
    source: &ScenarioSource,
    seed: u64,
    sizes: &[usize],
    started: Instant,
) -> CommandResult {
    use swarm_studies::bench::flight::{
        flight_csv, flight_fits, flight_plot, flight_row, flight_table,
    };
    let mut schedules = args.schedule.clone();
    schedules.dedup();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let pool = worker_pool(args.threads)?;
    let threads = pool.current_num_threads();
    let mut rows = Vec::new();
    for &n in sizes {
        let inst = Instance::new(source, n)
            .with_context(|| format!("building the instance with {n} followers"))?;
        let b = budget(&inst, args.budget_factor, args.max_steps);
        for &schedule in &schedules {
            let t0 = Instant::now();
            let row = pool.install(|| flight_row(&inst, schedule, args.trials, seed, b));
            if !super::cli::global().quiet {
                eprintln!(
                    "N = {n:>5} {:<10} {:>12.1} s flight, {:>12.1} steps, {:>10.1} dropped ticks ({:.1} s)",
                    schedule.name(),
                    row.mean_flight_s,
                    row.mean_steps,
                    row.mean_contention,
                    t0.elapsed().as_secs_f64()
                );
            }
            rows.push(row);
        }
    }
    let fits = flight_fits(&rows);
    let csv = args.out.join("flight.csv");
    let json_path = args.out.join("flight.json");
    let png = args.out.join("flight.png");
    let svg = args.out.join("flight.svg");
    std::fs::write(&csv, flight_csv(&rows))
        .with_context(|| format!("cannot write {}", csv.display()))?;
    let s = &source.base;
    let clocks = if schedules.contains(&controller::Schedule::Async) {
        format!(", async clocks {} Hz", s.run.tick_hz)
    } else {
        String::new()
    };
    let title = format!(
        "{}: flight time and gossip steps to converge vs N ({} trials/size, seed {seed}, {} m/s{clocks})",
        s.name, args.trials, s.swarm.speed_mps
    );
    flight_plot(&png, &svg, &title, &rows, &fits)?;
    let elapsed = started.elapsed().as_secs_f64();
    let doc = json!({
        "seed": seed,
        "scenario_origin": source.origin(),
        "rule": {
            "flight_s": "sum over rounds of the longest straight path any drone flies in the round (a drone behind a mover follows it) over swarm.speed_mps; exact perception, move_from = cell",
            "steps": "pair updates until the cells reach the targets",
            "initial": "the inside distribution, the same trial seeds for every schedule",
            "async": "every follower's Poisson clock (run.tick_hz, seeded per follower by controller::asynchronous::clock_seed(trial seed, i)) starts a gossip of (i, i+1) unless one of the two is held; the cells change at the start, both agents are held for the longest path of the two movers over swarm.speed_mps; flight_s = when the cells equal the targets and no motion is in flight; contention = dropped ticks",
            "factor": "mean sequential flight time / mean flight time of the row's schedule at the same N (factors: parallel, factors_async: async)",
        },
        "tick_hz": s.run.tick_hz,
        "trials": args.trials,
        "threads": threads,
        "elapsed_s": elapsed,
        "fits": fits,
        "factors": swarm_studies::bench::flight::flight_factors(&rows),
        "factors_async": swarm_studies::bench::flight::flight_factors_of(&rows, controller::Schedule::Async),
        "rows": rows,
    });
    write_json(&json_path, &doc)?;
    print!("{}", flight_table(&rows, &fits));
    println!(
        "\nwrote {}, {}, {}, {} ({elapsed:.1} s, {threads} threads, seed {seed})",
        csv.display(),
        json_path.display(),
        png.display(),
        svg.display()
    );
    Ok(ExitCode::SUCCESS)
}
