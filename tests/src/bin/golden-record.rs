//! Records the golden seeded runs again: `cargo run -p swarm-e2e --bin golden-record [NAME ...]`
//! (all of `swarm_e2e::golden::CASES` without names). Only for a change of behaviour that is
//! intended and said in the commit; the test `tests/tests/golden.rs` only compares. Needs the
//! binaries (`cargo build --workspace --bins`).

use swarm_e2e::golden::{CASES, launch, record};

fn main() -> std::process::ExitCode {
    let names: Vec<String> = std::env::args().skip(1).collect();
    for n in &names {
        if !CASES.iter().any(|c| c.name == n) {
            eprintln!(
                "golden-record: no golden case {n:?}: expected one of {}",
                CASES.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
            );
            return std::process::ExitCode::from(2);
        }
    }
    for c in CASES
        .iter()
        .filter(|c| names.is_empty() || names.iter().any(|n| n == c.name))
    {
        let rounds = launch(c.name, c.scenario, c.extra);
        match record(c.name, &rounds) {
            Ok(file) => println!("{}: {} rounds -> {}", c.name, rounds.len(), file.display()),
            Err(e) => {
                eprintln!("golden-record: cannot write {}.jsonl: {e}", c.name);
                return std::process::ExitCode::from(1);
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
