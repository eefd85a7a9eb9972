//! What `swarm launch` does for viewers: write the header at the start, and with `--view`
//! start `swarm view` for its own run folder as a separate process (so the swarm never waits
//! for it) and wait for it at the end.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Where `swarm launch --view[=MODE]` sends the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ViewMode {
    /// `--view`, `--view=spawn` or `--view=spawn:PORT`: start a Rerun viewer (listening on
    /// PORT, 9876 by default).
    Spawn(Option<u16>),
    /// `--view=PORT`: serve on 127.0.0.1:PORT for `rerun --connect` while the run lasts.
    Serve(u16),
    /// `--view=FILE.rrd`: record to a file.
    Save(PathBuf),
    /// `--view=web`, `--view=web:WEB_PORT` or `--view=web:WEB_PORT:GRPC_PORT`: serve Rerun's
    /// web viewer (9090 by default) and the recording (9876) on 127.0.0.1, and go on serving
    /// after the run until Ctrl-C, so that a browser opened late still gets the whole run.
    Web {
        /// The web viewer's port.
        web: Option<u16>,
        /// The gRPC server's port.
        grpc: Option<u16>,
    },
}

impl ViewMode {
    /// Parses `spawn`, `spawn:PORT`, a port number, or a path ending in `.rrd`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if s == "spawn" {
            return Ok(Self::Spawn(None));
        }
        if let Some(p) = s.strip_prefix("spawn:") {
            return p
                .parse::<u16>()
                .map(|p| Self::Spawn(Some(p)))
                .map_err(|e| format!("--view={s:?}: {p:?} is not a port number ({e})"));
        }
        if let Ok(port) = s.parse::<u16>() {
            return Ok(Self::Serve(port));
        }
        if s == "web" || s.starts_with("web:") {
            let mut ports = s.split(':').skip(1).map(|p| {
                p.parse::<u16>()
                    .map_err(|e| format!("--view={s:?}: {p:?} is not a port number ({e})"))
            });
            let web = ports.next().transpose()?;
            let grpc = ports.next().transpose()?;
            if ports.next().is_some() {
                return Err(format!("--view={s:?}: expected web[:WEB_PORT[:GRPC_PORT]]"));
            }
            return Ok(Self::Web { web, grpc });
        }
        if s.ends_with(".rrd") {
            return Ok(Self::Save(PathBuf::from(s)));
        }
        Err(format!(
            "--view={s:?}: expected `spawn`, `spawn:PORT`, a port number (serve for `rerun --connect`), `web[:WEB_PORT[:GRPC_PORT]]` or a FILE.rrd"
        ))
    }

    fn args(&self) -> Vec<String> {
        match self {
            Self::Spawn(None) => vec!["--spawn".into()],
            Self::Spawn(Some(p)) => vec!["--spawn".into(), "--port".into(), p.to_string()],
            // Serving ends with the run, so that `swarm launch` does not wait for a Ctrl-C.
            Self::Serve(p) => vec!["--port".into(), p.to_string(), "--exit-at-end".into()],
            Self::Save(f) => vec!["--save".into(), f.display().to_string()],
            // Serving goes on after the run (a browser is opened by hand, maybe late).
            Self::Web { web, grpc } => {
                let mut a = vec!["--web".to_owned()];
                if let Some(w) = web {
                    a.extend(["--web-port".to_owned(), w.to_string()]);
                }
                if let Some(g) = grpc {
                    a.extend(["--port".to_owned(), g.to_string()]);
                }
                a
            }
        }
    }
}

/// The `swarm view` process of a launch.
#[derive(Debug)]
pub struct ViewChild {
    child: Child,
}

/// Starts `nice -n 10 swarm view RUN_DIR ...` (the same `swarm` binary) for the run in
/// `out_dir`; a spawned viewer is `viewer_bin` when given (`swarm view --viewer-bin`).
pub fn spawn_view(
    swarm: &Path,
    out_dir: &Path,
    mode: &ViewMode,
    viewer_bin: Option<&Path>,
) -> std::io::Result<ViewChild> {
    // At a lower CPU priority (nice 10): the viewer takes the CPU the swarm leaves.
    let child = Command::new("nice")
        .args(["-n", "10"])
        .arg(swarm)
        .arg("view")
        .arg(out_dir)
        .args(mode.args())
        .args(
            viewer_bin
                .filter(|_| matches!(mode, ViewMode::Spawn(_)))
                .map(|v| vec![std::ffi::OsStr::new("--viewer-bin"), v.as_os_str()])
                .unwrap_or_default(),
        )
        // Its progress lines would mix with the launch's report; its errors still show.
        .stdout(std::process::Stdio::null())
        .spawn()?;
    Ok(ViewChild { child })
}

impl ViewChild {
    /// Waits for the viewer process. It ends by itself once the run's `summary.json` is
    /// written; when the launch failed before any
    /// summary, it is asked to stop (SIGTERM), then killed after `grace`.
    pub fn finish(mut self, launch_failed: bool, grace: Duration) {
        if launch_failed {
            let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
            let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
            let deadline = Instant::now() + grace;
            while Instant::now() < deadline {
                if matches!(self.child.try_wait(), Ok(Some(_))) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
        }
        match self.child.wait() {
            Ok(s) if !s.success() => {
                tracing::warn!(status = %s, "swarm view ended with an error");
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "cannot wait for swarm view"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_modes_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!(ViewMode::parse("spawn"), Ok(ViewMode::Spawn(None)));
        assert_eq!(
            ViewMode::parse("spawn:9001"),
            Ok(ViewMode::Spawn(Some(9001)))
        );
        let e = ViewMode::parse("spawn:x").expect_err("bad port");
        assert!(e.contains("\"x\" is not a port number"), "{e}");
        assert_eq!(ViewMode::parse("9877"), Ok(ViewMode::Serve(9877)));
        assert_eq!(
            ViewMode::parse("out/run.rrd"),
            Ok(ViewMode::Save("out/run.rrd".into()))
        );
        assert_eq!(
            ViewMode::parse("web"),
            Ok(ViewMode::Web {
                web: None,
                grpc: None
            })
        );
        assert_eq!(
            ViewMode::parse("web:9091:9877"),
            Ok(ViewMode::Web {
                web: Some(9091),
                grpc: Some(9877)
            })
        );
        assert!(ViewMode::parse("web:x").is_err());
        assert!(ViewMode::parse("web:1:2:3").is_err());
        let e = ViewMode::parse("nope").expect_err("bad");
        assert!(e.contains("expected `spawn`"), "{e}");
    }
}
