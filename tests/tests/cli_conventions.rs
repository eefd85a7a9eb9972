//! What every `swarm` command shares, through the real binary: `--set` overrides, completions
//! and the man page, the version with its commit, value lists in help and errors, the global
//! `-q`, progress on a terminal, and error messages without Rust debug syntax.

use std::path::Path;
use std::process::Command;
use std::time::Duration;
use swarm_e2e::cli::{json, stderr, swarm};
use swarm_e2e::{Launched, Scenario};

const WATCHDOG: Duration = Duration::from_secs(240);

/// The subcommands `swarm --help` lists.
fn subcommands() -> Vec<String> {
    let out = swarm(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let list: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .filter(|c| c != "help")
        .collect();
    assert!(
        list.len() >= 13,
        "too few subcommands in --help: {list:?}\n{text}"
    );
    for c in ["check", "launch", "plot", "completions", "man"] {
        assert!(list.iter().any(|x| x == c), "{c} not in {list:?}");
    }
    list
}

#[test]
fn set_overrides_a_key_before_validation_and_is_recorded() {
    let out = swarm(&[
        "check",
        "--json",
        "--set",
        "swarm.followers=4",
        "--set",
        "run.schedule=parallel",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["scenario"]["swarm"]["followers"], 4);
    assert_eq!(v["scenario"]["run"]["schedule"], "parallel");
    assert_eq!(v["initial"].as_array().map(Vec::len), Some(4));
    assert_eq!(
        v["scenario"]["overrides"],
        serde_json::json!(["swarm.followers=4", "run.schedule=parallel"])
    );
    // Without overrides the list is empty and the default has 8 followers.
    let v = json(&swarm(&["check", "--json"]));
    assert_eq!(v["scenario"]["swarm"]["followers"], 8);
    assert_eq!(v["scenario"]["overrides"], serde_json::json!([]));
}

#[test]
fn a_bad_override_is_an_error_naming_the_key_and_what_is_expected() {
    let out = swarm(&["check", "--set", "swarm.follower=4"]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(
        e.contains("--set swarm.follower=4") && e.contains("followers"),
        "{e}"
    );
    let out = swarm(&["check", "--set", "vehicle.mass=2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("[vehicle]"), "{}", stderr(&out));
    // A value out of range is refused by the validation, naming the override and the range.
    let out = swarm(&["check", "--set", "swarm.followers=1"]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(
        e.contains("with --set swarm.followers=1") && e.contains("2..="),
        "{e}"
    );
    let out = swarm(&["check", "--set", "swarm.followers"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("KEY=VALUE"), "{}", stderr(&out));
}

#[test]
fn a_launch_records_its_overrides_and_its_build_in_summary_json() {
    let sc = Scenario::line("cli-set", 5, 3).perception("model = \"exact\"");
    let l = Launched::run(
        "cli-set",
        Some(&sc.toml()),
        &["--set", "swarm.followers=2", "--set", "seed=9"],
        WATCHDOG,
    );
    let s = l.summary();
    assert!(l.out.status.success(), "{}", l.out.stderr);
    assert_eq!(s["scenario"]["swarm"]["followers"], 2);
    assert_eq!(s["seed"], 9);
    assert_eq!(
        s["scenario"]["overrides"],
        serde_json::json!(["swarm.followers=2", "seed=9"])
    );
    // The versions come from the build: the lock file's, and the commit of this checkout.
    let lock = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.lock"))
        .expect("Cargo.lock");
    for name in ["iceoryx2", "zenoh", "opencv", "rerun"] {
        let key = format!("name = \"{name}\"\nversion = \"");
        let i = lock.find(&key).expect("in Cargo.lock") + key.len();
        let version = &lock[i..i + lock[i..].find('"').expect("quote")];
        assert_eq!(s["versions"][name], version, "{name}: {:#}", s["versions"]);
    }
    assert_eq!(s["versions"]["profile"], "debug");
    let commit = s["versions"]["commit"].as_str().expect("commit");
    assert!(commit.starts_with(&head()[..12]), "{commit} vs {}", head());
    assert!(
        s["versions"]["opencv_library"]
            .as_str()
            .is_some_and(|v| v.starts_with('4'))
    );
}

/// This checkout's HEAD commit.
fn head() -> String {
    let out = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("git");
    String::from_utf8_lossy(&out.stdout).trim().to_owned()
}

#[test]
fn the_version_names_the_commit_the_profile_and_the_dependencies() {
    let out = swarm(&["--version"]);
    assert!(out.status.success());
    let v = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(v.starts_with("swarm 0.1.0 (commit "), "{v}");
    assert!(
        v.contains(&head()[..12]) && v.contains("debug build"),
        "{v}"
    );
    for dep in [
        "iceoryx2 ",
        "zenoh ",
        "opencv ",
        "rerun ",
        "OpenCV library 4.",
    ] {
        assert!(v.contains(dep), "{dep} not in {v}");
    }
}

#[test]
fn completions_for_every_shell_and_the_man_pages_name_every_subcommand() {
    let subs = subcommands();
    for shell in ["bash", "zsh", "fish"] {
        let out = swarm(&["completions", shell]);
        assert!(out.status.success(), "{shell}: {}", stderr(&out));
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        for c in &subs {
            assert!(text.contains(c.as_str()), "{shell} completions lack {c}");
        }
    }
    // Completions also know a flag's values.
    let bash = String::from_utf8_lossy(&swarm(&["completions", "bash"]).stdout).into_owned();
    assert!(
        bash.contains("sequential parallel async"),
        "no schedule values in bash"
    );
    let man = String::from_utf8_lossy(&swarm(&["man"]).stdout).into_owned();
    assert!(
        man.starts_with(".ie") || man.contains(".TH swarm 1"),
        "not roff: {man:.200}"
    );
    for c in &subs {
        assert!(
            man.contains(&format!("swarm\\-{c}")) || man.contains(c.as_str()),
            "man lacks {c}"
        );
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let out = swarm(&["man", "--out", &dir.path().display().to_string()]);
    assert!(out.status.success(), "{}", stderr(&out));
    for c in &subs {
        let page = dir.path().join(format!("swarm-{c}.1"));
        let text = std::fs::read_to_string(&page).unwrap_or_else(|e| panic!("{page:?}: {e}"));
        assert!(text.contains(&format!(".TH swarm-{c} 1")), "{page:?}");
    }
}

#[test]
fn flags_with_a_fixed_set_of_values_list_them_in_help_and_errors() {
    let help = String::from_utf8_lossy(&swarm(&["launch", "--help"]).stdout).into_owned();
    assert!(
        help.contains("[possible values: sequential, parallel, async]"),
        "{help}"
    );
    assert!(help.contains("[possible values: cell, estimate]"), "{help}");
    for (args, values) in [
        (
            &["launch", "--schedule", "ring"][..],
            "sequential, parallel, async",
        ),
        (&["calibrate", "--detector", "surf"][..], "orb, sift, akaze"),
        (
            &["calibrate", "--env", "desert"][..],
            "neighborhood, mountains, karst",
        ),
        (
            &["render", "--env", "desert"][..],
            "neighborhood, mountains, karst, image",
        ),
        (&["perceive", "--matcher", "knn", "a", "b"][..], "bf, flann"),
        (
            &["bench", "--schedule", "ring"][..],
            "sequential, parallel, async",
        ),
        (
            &["check", "--color", "sometimes"][..],
            "auto, always, never",
        ),
    ] {
        let out = swarm(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let e = stderr(&out);
        assert!(e.contains(values), "{args:?}: {e}");
    }
}

/// Runs `swarm ARGS` on a pseudo-terminal (`script`) and returns what it drew.
fn on_a_terminal(args: &str) -> String {
    let out = Command::new("script")
        .args([
            "-qec",
            &format!("{} {args}", swarm_e2e::bin("swarm").display()),
            "/dev/null",
        ])
        .env("COLUMNS", "160")
        .output()
        .expect("script (util-linux) runs");
    assert!(
        out.status.success(),
        "{args}: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn progress_is_drawn_on_a_terminal_and_not_with_quiet_or_into_a_pipe() {
    let drawn = on_a_terminal("simulate --trials 3000 --max-steps 20000");
    assert!(drawn.contains("trials") && drawn.contains("ETA"), "{drawn}");
    let quiet = on_a_terminal("-q simulate --trials 3000 --max-steps 20000");
    assert!(!quiet.contains("ETA"), "{quiet}");
    // Into a pipe: no bar either (stderr is not a terminal).
    let out = swarm(&["simulate", "--trials", "300"]);
    assert!(out.status.success());
    assert!(!stderr(&out).contains("ETA"), "{}", stderr(&out));
}

#[test]
fn launch_bench_and_verify_draw_their_progress_on_a_terminal() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let run_id = swarm_e2e::unique_run_id("cli-live");
    // The launch's live line: rounds against the budget, with the monitors.
    let drawn = on_a_terminal(&format!(
        "launch --set swarm.followers=3 --out {} --run-id {run_id}",
        out.display()
    ));
    assert!(drawn.contains("round ") && drawn.contains("ETA"), "{drawn}");
    assert!(
        drawn.contains("z-spread") && drawn.contains("converged"),
        "{drawn}"
    );
    let bench = dir.path().join("bench");
    let drawn = on_a_terminal(&format!(
        "bench --n 2,3 --trials 40 --out {}",
        bench.display()
    ));
    assert!(drawn.contains("trials") && drawn.contains("ETA"), "{drawn}");
    let drawn = on_a_terminal("verify --set swarm.followers=3");
    assert!(drawn.contains("exploring the reachable states"), "{drawn}");
}

#[test]
fn errors_show_values_not_rust_syntax_and_name_an_unknown_table_as_itself() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("v.toml");
    std::fs::write(&file, "[run]\nmax_rounds = 5\n[vehicle]\nmass = 1\n").expect("write");
    let out = swarm(&["check", &file.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(e.contains("key vehicle") && !e.contains("key run"), "{e}");
    let hosts = dir.path().join("hosts.toml");
    std::fs::write(
        &hosts,
        "[[hosts]]\nname = \"a\"\nendpoint = \"10.0.0.2\"\n[[hosts]]\nname = \"b\"\nendpoint = \"tcp/10.0.0.3:7447\"\n",
    )
    .expect("write");
    let run = dir.path().join("run");
    let out = swarm(&[
        "launch",
        "--hosts",
        &hosts.display().to_string(),
        "--out",
        &run.display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(
        e.contains("hosts[0].endpoint = \"10.0.0.2\"") && !e.contains("Some("),
        "{e}"
    );
    // Refused before anything was written: no run folder is left behind.
    assert!(!run.exists(), "a refused launch left {}", run.display());
}

#[test]
fn the_licenses_and_the_citation_are_shipped() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let read =
        |f: &str| std::fs::read_to_string(root.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    assert!(read("LICENSE-MIT").contains("Permission is hereby granted"));
    assert!(read("LICENSE-APACHE").contains("Apache License"));
    let cff = read("CITATION.cff");
    assert!(cff.contains("cff-version: 1.2.0"));
    assert!(cff.contains("Assuring Safety of Vision-Based Swarm Formation Control"));
    for author in ["Hsieh", "Koh", "Li", "Mitra"] {
        assert!(cff.contains(author), "{author}");
    }
    let cargo = read("Cargo.toml");
    assert!(cargo.contains("license = \"MIT OR Apache-2.0\""));
    assert!(
        !cargo.contains("example.invalid"),
        "a made-up repository URL"
    );
}
