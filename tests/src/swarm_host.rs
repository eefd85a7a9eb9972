//! `swarm host` and `swarm launch --hosts` on a [`Lab`]: what the tests between hosts share.
//!
//! One builder starts `swarm host` on a host of the lab, whatever the test varies:
//!
//! ```no_run
//! use std::time::Duration;
//! use swarm_e2e::netlab::Lab;
//! use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file};
//!
//! let Some(lab) = Lab::or_skip("doc", 2) else { return };
//! let creds = swarm_e2e::write_file(lab.path(), "credentials", "swarm:pw\n");
//! let limit = Duration::from_secs(240);
//! let served: Vec<SwarmHost> = (0..2)
//!     .map(|h| {
//!         SwarmHost::builder(&lab, h, &creds)
//!             .clock_skew_us(if h == 1 { 2_500_000.0 } else { 0.0 })
//!             .args(&["--lease-ms", "2000"])
//!             .limit(limit)
//!             .start()
//!     })
//!     .collect();
//! let file = write_hosts_file(&lab, lab.path(), 2, "pw");
//! # let (scenario, out) = (lab.path().join("s.toml"), lab.path().join("out"));
//! let mut run = launch_on(&lab, 0, &scenario, &out, &["--hosts", file.to_str().unwrap()]);
//! run.wait(limit);
//! ```

use std::ops::{Deref, DerefMut};
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::netlab::{HostChild, Lab};

/// The port every `swarm host` of a lab listens on (each host has an address of its own).
pub const PORT: u16 = 7447;

/// A `swarm host` running on a host of a [`Lab`], started by [`SwarmHostBuilder::start`]: the
/// [`HostChild`] it is (it derefs to it), with its endpoint and run folder.
#[derive(Debug)]
pub struct SwarmHost {
    child: HostChild,
    endpoint: String,
    runs: PathBuf,
}

/// How to start a [`SwarmHost`]; see [`SwarmHost::builder`].
#[derive(Debug, Clone)]
pub struct SwarmHostBuilder<'a> {
    lab: &'a Lab,
    h: usize,
    credentials: PathBuf,
    swarm: Option<PathBuf>,
    tls: Option<Vec<String>>,
    env: Vec<(String, String)>,
    args: Vec<String>,
    limit: Duration,
}

impl SwarmHost {
    /// `swarm host` on host `h` of `lab`, with the name `h<h>`, the deployment credential file
    /// `credentials` and its run folders under `<lab>/h<h>-runs`, listening on
    /// `tcp/<addr>:7447` unless [`SwarmHostBuilder::tls`] says otherwise.
    pub fn builder<'a>(lab: &'a Lab, h: usize, credentials: &Path) -> SwarmHostBuilder<'a> {
        SwarmHostBuilder {
            lab,
            h,
            credentials: credentials.to_owned(),
            swarm: None,
            tls: None,
            env: Vec::new(),
            args: Vec::new(),
            limit: Duration::from_secs(240),
        }
    }

    /// The endpoint it listens on (`tcp/<addr>:7447` or `quic/<addr>:7447`).
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The folder its runs go to (`<lab>/h<h>-runs`; made by the first run).
    pub fn runs_dir(&self) -> &Path {
        &self.runs
    }

    /// The process, without the rest.
    pub fn into_child(self) -> HostChild {
        self.child
    }
}

impl Deref for SwarmHost {
    type Target = HostChild;

    fn deref(&self) -> &HostChild {
        &self.child
    }
}

impl DerefMut for SwarmHost {
    fn deref_mut(&mut self) -> &mut HostChild {
        &mut self.child
    }
}

impl SwarmHostBuilder<'_> {
    /// The `swarm` binary at `swarm` (a benchmark's `--bin-dir`) instead of this build's.
    pub fn swarm_bin(mut self, swarm: &Path) -> Self {
        self.swarm = Some(swarm.to_owned());
        self
    }

    /// Listens on `quic/<addr>:7447` (encrypted) with the `swarm host` arguments `tls`
    /// (`--tls-ca`, `--tls-cert`, `--tls-key`; see [`crate::tls::host_args`]).
    pub fn tls(mut self, tls: &[String]) -> Self {
        self.tls = Some(tls.to_vec());
        self
    }

    /// Sets the environment variable `key` for `swarm host` (and so for the agents it starts).
    pub fn env(mut self, key: &str, value: &str) -> Self {
        self.env.push((key.to_owned(), value.to_owned()));
        self
    }

    /// Makes the host's clock read `us` microseconds off (`SWARM_TEST_CLOCK_SKEW_US`, inherited
    /// by the agents it starts).
    pub fn clock_skew_us(self, us: f64) -> Self {
        self.env("SWARM_TEST_CLOCK_SKEW_US", &format!("{us}"))
    }

    /// More arguments for `swarm host` (e.g. `--lease-ms 2000`), after the TLS ones.
    pub fn args(mut self, args: &[&str]) -> Self {
        self.args.extend(args.iter().map(|a| (*a).to_owned()));
        self
    }

    /// How long it may take to print `listening` (a hang detector; 240 s unless set).
    pub fn limit(mut self, limit: Duration) -> Self {
        self.limit = limit;
        self
    }

    /// Starts `swarm host --listen <protocol>/<addr>:7447 --name h<h> --credentials C --folder
    /// <lab>/h<h>-runs [TLS...] [ARGS...]` on the host and returns once it printed `listening`.
    pub fn start(self) -> SwarmHost {
        let (lab, h) = (self.lab, self.h);
        let protocol = if self.tls.is_some() { "quic" } else { "tcp" };
        let endpoint = format!("{protocol}/{}:{PORT}", lab.addr(h));
        let runs = lab.path().join(format!("h{h}-runs"));
        let name = format!("h{h}");
        let (creds, folder) = (
            self.credentials.display().to_string(),
            runs.display().to_string(),
        );
        let mut args = vec![
            "host",
            "--listen",
            &endpoint,
            "--name",
            &name,
            "--credentials",
            &creds,
            "--folder",
            &folder,
        ];
        args.extend(self.tls.iter().flatten().map(String::as_str));
        args.extend(self.args.iter().map(String::as_str));
        let env: Vec<(&str, &str)> = self
            .env
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        let swarm = self.swarm.unwrap_or_else(|| crate::bin("swarm"));
        let mut child = lab.spawn_env(h, &swarm, &args, &env);
        child.wait_line("listening", self.limit);
        SwarmHost {
            child,
            endpoint,
            runs,
        }
    }
}

/// Writes `<dir>/hosts.toml` for hosts `0..k` of `lab` (names `h<h>`, endpoints
/// `tcp/<addr>:7447`) with the credential `swarm:<password>`.
pub fn write_hosts_file(lab: &Lab, dir: &Path, k: usize, password: &str) -> PathBuf {
    let endpoints: Vec<String> = (0..k)
        .map(|h| format!("tcp/{}:{PORT}", lab.addr(h)))
        .collect();
    write_hosts_toml(dir, &endpoints, Some(password))
}

/// Writes `<dir>/hosts.toml` naming hosts `h0, h1, ...` at `endpoints` (e.g. a relay's), with
/// the credential `swarm:<password>` when given and no `[auth]` otherwise.
pub fn write_hosts_toml(dir: &Path, endpoints: &[String], password: Option<&str>) -> PathBuf {
    let mut text = match password {
        Some(p) => format!("[auth]\nuser = \"swarm\"\npassword = \"{p}\"\n"),
        None => String::new(),
    };
    for (h, e) in endpoints.iter().enumerate() {
        text.push_str(&format!("[[hosts]]\nname = \"h{h}\"\nendpoint = \"{e}\"\n"));
    }
    crate::write_file(dir, "hosts.toml", &text)
}

/// Starts `swarm launch SCENARIO --out OUT --run-id <unique> --quiet EXTRA...` on host `h` of
/// `lab`.
pub fn launch_on(lab: &Lab, h: usize, scenario: &Path, out: &Path, extra: &[&str]) -> HostChild {
    let run_id = crate::unique_run_id("mh");
    let (scenario, out) = (scenario.display().to_string(), out.display().to_string());
    let mut args = vec![
        "launch", &scenario, "--out", &out, "--run-id", &run_id, "--quiet",
    ];
    args.extend_from_slice(extra);
    lab.spawn(h, &crate::bin("swarm"), &args)
}

/// Launches `scenario` on host 0 of `lab` over the hosts file `file` (start-up timeout 3 s) and
/// asserts it is refused: it fails, its error holds every one of `expect`, and no host of
/// `served` made a run folder or started a run.
pub fn assert_launch_refused(
    lab: &Lab,
    scenario: &Path,
    file: &Path,
    served: &mut [SwarmHost],
    expect: &[&str],
    limit: Duration,
) {
    let out = lab.path().join("refused");
    let file_arg = file.display().to_string();
    let mut refused = launch_on(
        lab,
        0,
        scenario,
        &out,
        &["--hosts", &file_arg, "--startup-timeout-ms", "3000"],
    );
    let exit = refused.wait(limit);
    assert!(!exit.status.success(), "{exit:?}");
    assert!(
        expect.iter().all(|e| exit.stderr.contains(e)),
        "the error should say {expect:?}: {}",
        exit.stderr
    );
    for (h, host) in served.iter_mut().enumerate() {
        assert!(!host.runs_dir().exists(), "host {h} made a run folder");
        // The host serves until stopped; what it printed so far is what this reads.
        let exit = host.wait(Duration::from_millis(500));
        assert!(
            !exit.stdout.iter().any(|l| l.starts_with("run ")),
            "host {h} started a run: {:?}",
            exit.stdout
        );
    }
}

/// The reference run of a test between hosts: `swarm launch SCENARIO --out OUT --run-id
/// <unique TAG> --quiet` on this machine, asserted to print no error.
pub fn launch_one_host(scenario: &Path, out: &Path, tag: &str, limit: Duration) {
    let r = crate::run(
        &crate::bin("swarm"),
        &[
            "launch",
            scenario.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            "--run-id",
            &crate::unique_run_id(tag),
            "--quiet",
        ],
        limit,
    );
    assert!(!r.stderr.contains("error:"), "{}", r.stderr);
}
