//! The golden seeded runs: the scenarios of `tests/golden/*.toml`, launched with the real
//! binaries, whose `rounds.jsonl` must stay what `tests/golden/<name>.jsonl` recorded.
//! `tests/tests/golden.rs` compares (it never writes a golden file); recording is its own
//! command, `cargo run -p swarm-e2e --bin golden-record [NAME ...]`, for a change of behaviour
//! that is intended and said in the commit.

use crate::{Sandbox, run_launch, seeded_rounds, summary};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The watchdog of one golden launch.
pub const WATCHDOG: Duration = Duration::from_secs(600);

/// One recorded golden file: its name (`<name>.jsonl`), the scenario it launches
/// (`<scenario>.toml`) and the extra `swarm launch` arguments.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    /// The golden file's stem.
    pub name: &'static str,
    /// The scenario file's stem.
    pub scenario: &'static str,
    /// Extra arguments of `swarm launch`.
    pub extra: &'static [&'static str],
}

/// Every recorded golden file.
pub const CASES: [Case; 8] = [
    Case {
        name: "exact",
        scenario: "exact",
        extra: &[],
    },
    Case {
        name: "contract",
        scenario: "contract",
        extra: &[],
    },
    Case {
        name: "lognormal",
        scenario: "lognormal",
        extra: &[],
    },
    Case {
        name: "lognormal-move-from-estimate",
        scenario: "lognormal",
        extra: &["--move-from", "estimate"],
    },
    Case {
        name: "dropout",
        scenario: "dropout",
        extra: &[],
    },
    Case {
        name: "vision",
        scenario: "vision",
        extra: &[],
    },
    Case {
        name: "v",
        scenario: "v",
        extra: &[],
    },
    Case {
        name: "circle",
        scenario: "circle",
        extra: &[],
    },
];

/// `tests/golden/`.
pub fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("golden")
}

/// Launches `tests/golden/<scenario>.toml` with `extra` arguments in its own sandbox and
/// returns its seeded rounds (the wall-clock keys removed). Panics when the launch failed as
/// a run (exit codes other than 0, 1 and 4) or its exit code 4 disagrees with
/// `summary.json`'s `safe`.
pub fn launch(tag: &str, scenario: &str, extra: &[&str]) -> Vec<Value> {
    let path = golden_dir().join(format!("{scenario}.toml"));
    let sandbox = Sandbox::new(&format!("golden-{tag}"));
    let out = sandbox.out_dir();
    let f = run_launch(Some(&path), &out, sandbox.run_id(), extra, WATCHDOG);
    // 4: the run broke safety (summary.json says so); the rounds are compared all the same.
    assert!(
        matches!(f.status.code(), Some(0 | 1 | 4)),
        "{tag}: swarm launch exited with {:?}\n{}",
        f.status,
        f.stderr
    );
    let s = summary(&out);
    assert_eq!(
        f.status.code() == Some(4),
        s["safe"] == Value::Bool(false),
        "{tag}: exit code 4 exactly when summary.json says the run broke safety: {s}"
    );
    let got = seeded_rounds(&out);
    assert!(!got.is_empty(), "{tag}: no round recorded");
    got
}

/// The rounds of `tests/golden/<name>.jsonl`.
pub fn recorded(name: &str) -> Vec<Value> {
    let file = golden_dir().join(format!("{name}.jsonl"));
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (record it with `cargo run -p swarm-e2e --bin golden-record {name}`)",
            file.display()
        )
    });
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l).unwrap_or_else(|e| panic!("{}:{}: {e}", file.display(), i + 1))
        })
        .collect()
}

/// Writes `rounds` as `tests/golden/<name>.jsonl`.
pub fn record(name: &str, rounds: &[Value]) -> std::io::Result<PathBuf> {
    let file = golden_dir().join(format!("{name}.jsonl"));
    let text: String = rounds.iter().map(|r| format!("{r}\n")).collect();
    std::fs::write(&file, text)?;
    Ok(file)
}
