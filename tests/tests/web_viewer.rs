//! End-to-end test of the web viewer: `swarm launch --view=web:WEB:GRPC` of a short seeded
//! swarm (real `swarm` and `agent` processes; its `swarm view` serves Rerun's web viewer and the
//! recording), opened in a real browser: `tests/web/check_viewer.py` drives Debian's chromium
//! (headless, software WebGL) with Playwright and asks the wasm viewer itself what it loaded.
//!
//! It needs chromium (`/usr/bin/chromium`) and Playwright for Python; `bash
//! scripts/install-deps.sh` installs both. Without them the test fails (it never skips).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use swarm_e2e::watchdog::{WATCHDOG, Watched, launch_args, signal, view_child};
use swarm_e2e::{Scenario, bin, unique_run_id, write_file};

/// Debian's chromium, which the check script drives.
const CHROMIUM: &str = "/usr/bin/chromium";

/// The rounds the launched swarm flies.
const ROUNDS: u64 = 40;

/// Fails, saying how to install them, when chromium or Playwright for Python is missing.
fn require_browser() {
    assert!(
        Path::new(CHROMIUM).exists(),
        "{CHROMIUM} is missing: `bash scripts/install-deps.sh` installs chromium and Playwright"
    );
    let pw = Command::new("python3")
        .args(["-c", "import playwright.sync_api"])
        .status();
    assert!(
        pw.is_ok_and(|s| s.success()),
        "Playwright for Python is missing (python3 cannot import playwright): `bash \
         scripts/install-deps.sh` installs chromium and Playwright"
    );
}

/// A local TCP port nobody listens on now (the OS picks it).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// `tests/web/check_viewer.py`.
fn check_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("web/check_viewer.py")
}

/// Runs the browser check on `url` under the watchdog: its exit status, its JSON report and
/// its stderr.
fn check_in_browser(
    url: &str,
    run_id: &str,
    screenshot: &Path,
    timeout_s: u32,
) -> (bool, Value, String) {
    let child = Command::new("python3")
        .arg(check_script())
        .args(["--url", url, "--run-id", run_id])
        .args(["--rounds", &ROUNDS.to_string()])
        .arg("--screenshot")
        .arg(screenshot)
        .args(["--timeout", &timeout_s.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python3 tests/web/check_viewer.py");
    let out = swarm_e2e::watchdog::wait(child, "the browser check");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "the browser check printed no JSON ({e}); stderr:\n{stderr}\nstdout:\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    (out.status.success(), report, stderr)
}

#[test]
fn launch_with_view_web_serves_the_run_to_a_browser_and_the_viewer_loads_all_of_it() {
    require_browser();
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = Scenario::line("web-e2e", 7, 8)
        .initial("kind = \"random\"\nradial_spread = 3\nangular_spread = 3")
        .perception("model = \"exact\"")
        .toml();
    let sc = write_file(tmp.path(), "scenario.toml", &text);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("web");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let (web_port, grpc_port) = (free_port(), free_port());
    let view_arg = format!("--view=web:{web_port}:{grpc_port}");
    let rounds = ROUNDS.to_string();
    let mut args = launch_args(sc_s, out_s, &run_id, &rounds);
    args.push(&view_arg);
    let mut launch = Watched::start(&args);
    // The launch's `swarm view` prints the URL to open (its stderr is the launch's).
    let url = launch.wait_line(|l| {
        l.strip_prefix(&format!("swarm view: web viewer of run {run_id}: open "))
            .map(str::to_owned)
    });
    assert_eq!(
        url,
        format!("http://127.0.0.1:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy")
    );
    // The short run ends; the web viewer goes on serving it (until Ctrl-C) for a browser
    // opened now.
    let deadline = Instant::now() + WATCHDOG;
    while !run_dir.join("summary.json").exists() {
        assert!(Instant::now() < deadline, "the run never ended");
        std::thread::sleep(Duration::from_millis(20));
    }
    let screenshot = bin("swarm")
        .parent()
        .and_then(Path::parent)
        .expect("the target dir")
        .join("web-viewer.png");
    let (passed, report, stderr) = check_in_browser(&url, &run_id, &screenshot, 150);
    assert!(
        passed,
        "the browser check failed:\n{stderr}\n{report:#}\n(screenshot: {})",
        screenshot.display()
    );
    // What the viewer in the page says it holds: the run, every round.
    assert_eq!(
        report["viewer"]["recording_id"],
        run_id.as_str(),
        "{report:#}"
    );
    assert_eq!(report["viewer"]["range"]["min"], 0, "{report:#}");
    assert_eq!(report["viewer"]["range"]["max"], ROUNDS, "{report:#}");
    assert!(report["proxy_bytes"].as_u64() > Some(10_000), "{report:#}");

    // The check is not vacuous: the same viewer pointed at a gRPC port where nothing serves
    // loads no run, and the check says so.
    let wrong = url.replace(&format!(":{grpc_port}/"), &format!(":{}/", free_port()));
    let (passed, report, stderr) =
        check_in_browser(&wrong, &run_id, &tmp.path().join("wrong.png"), 45);
    assert!(
        !passed,
        "the check passed without the run's data:\n{report:#}"
    );
    assert!(
        stderr.contains("the viewer's recording is None"),
        "the failed check names the missing recording:\n{stderr}"
    );

    // Ctrl-C (as in a terminal, to the launch and its `swarm view`) stops the serving; the
    // launch then reports the finished run.
    signal("-INT", view_child(launch.pid()));
    signal("-INT", launch.pid());
    let (status, stdout, stderr) = launch.finish();
    assert!(
        status.success(),
        "swarm launch --view=web failed: {status}\n{stdout}\n{stderr}"
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary["rounds"], ROUNDS, "{summary:#}");
}
