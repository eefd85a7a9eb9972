//! The `swarm` binary's report commands (`check`, `verify`, `simulate`) run to completion, and
//! what they print read back: the shipped examples, the JSON on stdout, the stderr text.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shipped examples (`examples/` of the workspace).
pub fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// The path of the shipped example `name`.
pub fn example(name: &str) -> String {
    examples().join(name).display().to_string()
}

/// Runs `swarm ARGS` to its end (for commands that end by themselves) and returns its output.
pub fn swarm(args: &[&str]) -> Output {
    Command::new(crate::bin("swarm"))
        .args(args)
        .output()
        .expect("the swarm binary starts")
}

/// The one JSON object a command printed on stdout (`--json`).
pub fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// What a command printed on stderr.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}
