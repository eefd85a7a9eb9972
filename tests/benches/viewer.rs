//! The cost of watching a swarm, as ratios measured in one run, printed as a table.
//!
//! `cargo build --release -p orchestrator -p agent && cargo bench -p swarm-e2e --bench viewer`
//!
//! 1. `exact` perception, 8 followers: rounds per second of the same seeded `swarm launch
//!    --rounds R` without a viewer, with `swarm view --save FILE.rrd` following it from its start
//!    (`--view=FILE.rrd`), and with `swarm view` serving it on a port with no client
//!    (`--view=PORT`). The launches alternate (the order rotates each repetition); the ratio is
//!    taken per repetition against the run without a viewer, then the median. The CPU time of
//!    each launch's whole process tree (launch, agents, viewer) is measured next to it.
//! 2. `vision` perception, 2 followers: without frame recording and without a viewer, against
//!    frames recorded every 10th round (`--frames-every 10`) followed by `swarm view --save`.
//!
//! Environment: `VIEWER_BENCH_REPS` (default 5), `VIEWER_BENCH_ROUNDS` (default 60000),
//! `VIEWER_BENCH_VISION_ROUNDS` (default 40; 0 skips the vision table).

use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::{Scenario, bin, env_u64, median, run, summary, unique_run_id};

const WATCHDOG: Duration = Duration::from_secs(1800);

fn scenario(followers: usize, model: &str) -> String {
    Scenario::endless(&format!("viewer-bench-{followers}"), followers, model).toml()
}

/// User + system CPU seconds of this process's waited-for children (and theirs), from
/// `/proc/self/stat` (`cutime`, `cstime`, in clock ticks of 1/100 s).
fn children_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    // After the command name: state is field 3, so cutime (16) and cstime (17) are at 13, 14.
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (tick(13) + tick(14)) / 100.0
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// One launch; returns (rounds/s of its rounds loop, CPU seconds of its process tree).
fn launch(dir: &Path, scenario: &Path, rounds: u64, extra: &[String]) -> (f64, f64, Value) {
    let out = dir.join(unique_run_id("vbo"));
    let run_id = unique_run_id("vb");
    let mut args = vec![
        "launch".to_owned(),
        scenario.display().to_string(),
        "--out".to_owned(),
        out.display().to_string(),
        "--run-id".to_owned(),
        run_id,
        "--rounds".to_owned(),
        rounds.to_string(),
        "--quiet".to_owned(),
    ];
    args.extend(extra.iter().cloned());
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let cpu0 = children_cpu_s();
    let f = run(&bin("swarm"), &refs, WATCHDOG);
    let cpu = children_cpu_s() - cpu0;
    assert!(
        f.status.success(),
        "swarm {args:?} failed: {}\n{}",
        f.stdout,
        f.stderr
    );
    let s = summary(&out);
    assert_eq!(s["rounds"].as_u64(), Some(rounds), "{s:#}");
    let rps = s["rounds_per_second"].as_f64().expect("rounds_per_second");
    let frames = std::fs::read_to_string(out.join("frames.jsonl")).unwrap_or_default();
    let recs: Vec<Value> = frames
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let _ = std::fs::remove_dir_all(&out);
    (rps, cpu, Value::Array(recs))
}

/// The extra `swarm launch` arguments of a mode, given the temp dir and the repetition.
type ModeArgs = Box<dyn Fn(&Path, usize) -> Vec<String>>;

struct Mode {
    name: &'static str,
    args: ModeArgs,
}

/// Runs every mode `reps` times, alternating (the order rotates each repetition); prints the
/// table.
fn table(title: &str, dir: &Path, scenario: &Path, rounds: u64, reps: usize, modes: &[Mode]) {
    let m = modes.len();
    let mut rps = vec![Vec::new(); m];
    let mut cpu = vec![Vec::new(); m];
    let mut ratio = vec![Vec::new(); m];
    let mut frames: Vec<Value> = Vec::new();
    let load_before = loadavg();
    for rep in 0..reps {
        let mut this = vec![0.0; m];
        for k in 0..m {
            let i = (rep + k) % m;
            let (r, c, f) = launch(dir, scenario, rounds, &(modes[i].args)(dir, rep));
            this[i] = r;
            rps[i].push(r);
            cpu[i].push(c);
            if let Value::Array(f) = f {
                frames.extend(f);
            }
        }
        for i in 0..m {
            ratio[i].push(this[i] / this[0]);
        }
        eprintln!("  {title}: repetition {} of {reps} done", rep + 1);
    }
    println!("\n{title}: {rounds} rounds per launch, {reps} alternating repetitions");
    println!(
        "| {:<44} | {:>12} | {:>14} | {:>22} |",
        "viewer", "median r/s", "ratio to first", "CPU s per launch (tree)"
    );
    println!("|{:-<46}|{:->14}|{:->16}|{:->25}|", "", "", "", "");
    for i in 0..m {
        println!(
            "| {:<44} | {:>12.0} | {:>14.3} | {:>23.2} |",
            modes[i].name,
            median(rps[i].clone()),
            median(ratio[i].clone()),
            median(cpu[i].clone())
        );
    }
    let min_ratio = ratio
        .iter()
        .skip(1)
        .map(|r| median(r.clone()))
        .fold(f64::INFINITY, f64::min);
    if m > 1 {
        println!(
            "worst median ratio {min_ratio:.3}: {} (target: within 10 % of no viewer)",
            if min_ratio >= 0.9 { "met" } else { "NOT met" }
        );
    }
    if !frames.is_empty() {
        let get = |k: &str| -> Vec<f64> { frames.iter().filter_map(|f| f[k].as_f64()).collect() };
        let copy = get("copy_ms");
        let write = get("write_ms");
        let max = |v: &[f64]| v.iter().copied().fold(0.0f64, f64::max);
        println!(
            "frame recording ({} pairs): in the round {:.3} ms median ({:.3} max) to hand the two frames over; {:.1} ms median ({:.1} max) to write both PNGs in the background",
            frames.len(),
            median(copy.clone()),
            max(&copy),
            median(write.clone()),
            max(&write)
        );
    }
    println!("load average before: {load_before}; after: {}", loadavg());
}

fn main() {
    let reps = env_u64("VIEWER_BENCH_REPS", 5) as usize;
    let rounds = env_u64("VIEWER_BENCH_ROUNDS", 60_000);
    let vision_rounds = env_u64("VIEWER_BENCH_VISION_ROUNDS", 40);
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let exact = dir.join("exact.toml");
    std::fs::write(&exact, scenario(8, "exact")).expect("scenario");
    let modes = vec![
        Mode {
            name: "none",
            args: Box::new(|_, _| Vec::new()),
        },
        Mode {
            name: "swarm view --save FILE.rrd (from the start)",
            args: Box::new(|d, rep| {
                vec![format!(
                    "--view={}",
                    d.join(format!("b{rep}.rrd")).display()
                )]
            }),
        },
        Mode {
            name: "swarm view --port P (serving, no client)",
            args: Box::new(|_, rep| vec![format!("--view={}", 19_870 + rep)]),
        },
    ];
    table(
        "exact perception, 8 followers",
        dir,
        &exact,
        rounds,
        reps,
        &modes,
    );
    if vision_rounds > 0 {
        let vision = dir.join("vision.toml");
        std::fs::write(&vision, scenario(2, "vision")).expect("scenario");
        let modes = vec![
            Mode {
                name: "no frames, no viewer",
                args: Box::new(|_, _| vec!["--frames-every".into(), "0".into()]),
            },
            Mode {
                name: "frames every 10th round + swarm view --save",
                args: Box::new(|d, rep| {
                    vec![
                        "--frames-every".into(),
                        "10".into(),
                        format!("--view={}", d.join(format!("v{rep}.rrd")).display()),
                    ]
                }),
            },
        ];
        table(
            "vision perception, 2 followers",
            dir,
            &vision,
            vision_rounds,
            reps.min(3),
            &modes,
        );
    }
}
