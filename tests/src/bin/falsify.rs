//! The falsification benchmark: `falsify [--scenarios N] [--seeds K] [--campaign-seed S]
//! [--jobs J] [--csv FILE]`. Draws N random scenarios (`swarm_e2e::falsify`), checks each with
//! K seeds, launches every one `swarm check` calls `guaranteed` as real processes (and
//! explores the small ones with `swarm verify`), prints the counts and every false guarantee,
//! and exits 1 when there is one. Needs the binaries (`cargo build --workspace --bins`).

use std::time::{Duration, Instant};
use swarm_e2e::falsify::{Tally, campaign};

fn arg(args: &[String], name: &str, default: u64) -> Result<u64, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(default),
        Some(i) => args
            .get(i + 1)
            .ok_or(format!("{name}: expected a number after it"))?
            .parse()
            .map_err(|e| format!("{name} {:?}: {e}", args.get(i + 1))),
    }
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parsed = (|| -> Result<_, String> {
        Ok((
            arg(&args, "--scenarios", 100)? as usize,
            arg(&args, "--seeds", 3)?,
            arg(&args, "--campaign-seed", 2026)?,
            arg(&args, "--jobs", 2)? as usize,
        ))
    })();
    let (scenarios, seeds, campaign_seed, jobs) = match parsed {
        Ok(p) => p,
        Err(e) => {
            eprintln!("falsify: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let csv = args
        .iter()
        .position(|a| a == "--csv")
        .and_then(|i| args.get(i + 1).cloned());
    let seed_list: Vec<u64> = (1..=seeds).collect();
    let started = Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = scenarios * seed_list.len();
    let trials = campaign(
        campaign_seed,
        scenarios,
        &seed_list,
        jobs,
        Duration::from_secs(600),
        &|t| {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            eprintln!(
                "[{k}/{total}] scenario {} seed {}: {}{}",
                t.index,
                t.seed,
                t.verdict,
                t.failure
                    .as_deref()
                    .map(|f| format!(" FALSE GUARANTEE: {f}"))
                    .unwrap_or_default()
            );
        },
    );
    let tally = Tally::of(scenarios, &trials);
    println!(
        "falsification campaign: seed {campaign_seed}, {scenarios} scenarios x {} seeds, {:.0} s",
        seed_list.len(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", tally.table());
    let mut why: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    for t in &trials {
        for id in &t.failed_checks {
            *why.entry(id.as_str()).or_default() += 1;
        }
    }
    println!(
        "\nnot guaranteed because (a file can fail several checks): {}",
        why.iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for t in trials.iter().filter(|t| t.failure.is_some()) {
        println!(
            "\nFALSE GUARANTEE: scenario {} seed {}: {}\n{}",
            t.index,
            t.seed,
            t.failure.as_deref().unwrap_or(""),
            t.toml
        );
    }
    if let Some(path) = csv {
        let mut text = String::from(
            "index,seed,verdict,outcome,safety_violations,contract_violations,verify_safe,verify_converges,false_guarantee\n",
        );
        for t in &trials {
            text.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                t.index,
                t.seed,
                t.verdict,
                t.outcome.as_deref().unwrap_or(""),
                t.safety_violations,
                t.contract_violations,
                t.verify.map_or(String::new(), |v| v.0.to_string()),
                t.verify.map_or(String::new(), |v| v.1.to_string()),
                t.failure.is_some()
            ));
        }
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("falsify: cannot write {path}: {e}");
            return std::process::ExitCode::from(2);
        }
    }
    if tally.false_guaranteed > 0 {
        std::process::ExitCode::from(1)
    } else {
        std::process::ExitCode::SUCCESS
    }
}
