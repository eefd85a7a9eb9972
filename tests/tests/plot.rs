//! End-to-end tests of `swarm plot`: a short seeded `swarm launch` in its own temp dir and run
//! id, then the real binary draws it; the PNG decodes, the SVG carries the panels, the safe
//! set and one plotted line per recorded round; bad run folders are errors naming the file
//! and the line (exit code 2).

use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::{Finished, Launched, Scenario, bin, run};

const WATCHDOG: Duration = Duration::from_secs(240);

/// The panel titles the figure draws (`swarm_studies::run_plot::PANEL_TITLES`).
const PANELS: [&str; 5] = [
    "formation error: Σ|z| over the followers",
    "radial index error z_r per follower",
    "angular index error z_θ per follower",
    "consecutive distances over each motion against the safe set",
    "perception contract, estimates with Q(ŷ) = Q(y), per",
];

fn plot(args: &[&str]) -> Finished {
    let mut all = vec!["plot"];
    all.extend_from_slice(args);
    run(&bin("swarm"), &all, Duration::from_secs(120))
}

/// The width and height of a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(b.len() > 33, "{}: {} bytes", path.display(), b.len());
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(
        &b[12..16],
        b"IHDR",
        "{}: the first chunk is not IHDR",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

/// A short seeded run: `followers` followers, `perception` lines, at most 300 rounds.
fn launched(tag: &str, followers: usize, perception: &str, extra: &str) -> Launched {
    let text = Scenario::line("plot", 11, followers)
        .perception(perception)
        .max_rounds(300)
        .extra(extra)
        .toml();
    let l = Launched::run(tag, Some(&text), &[], WATCHDOG);
    assert!(
        l.out_dir().join("rounds.jsonl").is_file(),
        "{}",
        l.out.stderr
    );
    l
}

/// `swarm plot` drew `dir`'s run into `out`: the PNG decodes, the SVG holds every panel and the
/// safe set, and the command plotted as many lines as `summary.json` counts rounds.
fn assert_plotted(f: &Finished, run: &Path, out: &Path, summary: &Value, unit: &str) {
    assert!(
        f.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        f.stdout,
        f.stderr
    );
    let rounds = summary["rounds"].as_u64().expect("rounds");
    assert!(rounds > 0);
    let lines = std::fs::read_to_string(run.join("rounds.jsonl")).expect("rounds.jsonl");
    assert_eq!(lines.lines().count() as u64, rounds);
    let said = format!("plotted {rounds} {unit} of {}", run.display());
    assert!(
        f.stdout.contains(&said),
        "expected {said:?} in:\n{}",
        f.stdout
    );
    let (w, h) = png_size(&out.join("run.png"));
    assert!(w > 0 && h > 0, "{w} x {h}");
    let svg = std::fs::read_to_string(out.join("run.svg")).expect("run.svg");
    assert!(svg.starts_with("<svg"), "not an SVG");
    for title in PANELS {
        assert!(svg.contains(title), "the SVG lacks the panel {title:?}");
    }
    for key in ["d_min", "d_max"] {
        let d = summary["scenario"]["safety"][key].as_f64().expect(key);
        let text = format!("{key} = {d} m");
        assert!(svg.contains(&text), "the SVG lacks {text:?}");
    }
    let caption = format!("in {rounds} {unit}");
    assert!(
        svg.contains(&caption),
        "the contract panel lacks {caption:?}"
    );
}

#[test]
fn a_short_seeded_run_is_plotted_with_every_panel_and_every_round() {
    let l = launched("plot", 4, "model = \"exact\"", "");
    let run_dir = l.out_dir();
    let s = l.summary();
    let dir = run_dir.display().to_string();
    let f = plot(&[&dir]);
    assert_plotted(&f, &run_dir, &run_dir.join("plots"), &s, "rounds");
    // -o and the time axis.
    let other = l.sandbox.path().join("figs");
    let o = other.display().to_string();
    let f = plot(&[&dir, "-o", &o, "--x", "time"]);
    assert_plotted(&f, &run_dir, &other, &s, "rounds");
    let svg = std::fs::read_to_string(other.join("run.svg")).expect("run.svg");
    assert!(
        svg.contains("simulated seconds"),
        "the time axis is not labelled"
    );
}

#[test]
fn an_async_run_is_plotted_one_point_per_update() {
    let l = launched(
        "plotasync",
        3,
        "model = \"contract\"",
        "schedule = \"async\"\ntick_hz = 8",
    );
    let run_dir = l.out_dir();
    let f = plot(&[&run_dir.display().to_string()]);
    assert_plotted(
        &f,
        &run_dir,
        &run_dir.join("plots"),
        &l.summary(),
        "updates",
    );
}

/// A run folder with a hand-written `summary.json` and `rounds` as its `rounds.jsonl`.
fn fake_run(dir: &Path, rounds: &str) -> String {
    std::fs::create_dir_all(dir).expect("mkdir");
    let summary = r#"{"run_id":"fake","outcome":"converged","rounds":3,
        "scenario":{"safety":{"d_min":2.0,"d_max":20.0}}}"#;
    std::fs::write(dir.join("summary.json"), summary).expect("summary.json");
    std::fs::write(dir.join("rounds.jsonl"), rounds).expect("rounds.jsonl");
    dir.display().to_string()
}

/// The golden seeded `exact` run's first three lines (a real `rounds.jsonl`).
fn golden_lines() -> Vec<String> {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/exact.jsonl");
    let text = std::fs::read_to_string(&golden).expect("golden/exact.jsonl");
    text.lines().take(3).map(str::to_owned).collect()
}

fn assert_bad(f: &Finished, names: &[&str]) {
    assert_eq!(f.status.code(), Some(2), "stderr:\n{}", f.stderr);
    assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    for n in names {
        assert!(f.stderr.contains(n), "expected {n:?} in:\n{}", f.stderr);
    }
}

#[test]
fn bad_run_folders_are_errors_naming_the_file_and_the_line() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // A missing folder, and an empty one.
    let missing = tmp.path().join("nothing-here").display().to_string();
    assert_bad(&plot(&[&missing]), &["nothing-here", "does not exist"]);
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    assert_bad(
        &plot(&[&empty.display().to_string()]),
        &["empty/summary.json"],
    );
    // The golden lines plot; truncated, garbled or absent, they are errors at their line.
    let lines = golden_lines();
    let good = fake_run(&tmp.path().join("good"), &(lines.join("\n") + "\n"));
    let f = plot(&[&good]);
    assert!(f.status.success(), "{}", f.stderr);
    assert!(f.stdout.contains("plotted 3 rounds"), "{}", f.stdout);
    let truncated = format!(
        "{}\n{}\n{}",
        lines[0],
        lines[1],
        &lines[2][..lines[2].len() / 2]
    );
    let t = fake_run(&tmp.path().join("truncated"), &truncated);
    assert_bad(&plot(&[&t]), &["truncated/rounds.jsonl:3:", "expected"]);
    let garbled = format!("{}\n{{\"round\": \"two\"}}\n", lines[0]);
    let g = fake_run(&tmp.path().join("garbled"), &garbled);
    assert_bad(&plot(&[&g]), &["garbled/rounds.jsonl:2:", "expected"]);
    let none = fake_run(&tmp.path().join("none"), "");
    assert_bad(&plot(&[&none]), &["none/rounds.jsonl", "no rounds"]);
    // A summary without the safe set names the key.
    let nosafe = tmp.path().join("nosafe");
    fake_run(&nosafe, &lines[0]);
    std::fs::write(nosafe.join("summary.json"), r#"{"rounds":1,"scenario":{}}"#).expect("write");
    assert_bad(
        &plot(&[&nosafe.display().to_string()]),
        &["nosafe/summary.json", "scenario.safety.d_min"],
    );
}
