//! The `ip netns` plumbing of a [`Lab`](super::Lab): running `ip`, listing, emptying and
//! deleting namespaces, checking the tools, entering a namespace.

use std::path::Path;
use std::process::{Command, Stdio};

use super::Unavailable;

/// Every namespace a harness makes is named `swh-<pid>-<n>-...`, so a later harness can remove
/// those of a test process that died without its `Drop`.
pub(super) const PREFIX: &str = "swh-";

pub(super) fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run `ip`: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The names of the network namespaces on this machine (`ip netns list`).
pub fn netns_list() -> Vec<String> {
    Command::new("ip")
        .args(["netns", "list"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// The processes whose network namespace is `netns`.
pub(super) fn netns_pids(netns: &str) -> Vec<i32> {
    Command::new("ip")
        .args(["netns", "pids", netns])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect()
        })
        .unwrap_or_default()
}

pub(super) fn kill_and_delete(netns: &str) {
    for pid in netns_pids(netns) {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(pid),
            nix::sys::signal::Signal::SIGKILL,
        );
    }
    // A killed process leaves the namespace only once it is reaped; `ip netns del` works anyway
    // (the namespace goes when its last process does).
    let _ = ip(&["netns", "del", netns]);
}

/// Removes the namespaces of harnesses whose test process is gone.
pub(super) fn remove_stale() {
    for ns in netns_list() {
        let Some(rest) = ns.strip_prefix(PREFIX) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            kill_and_delete(&ns);
        }
    }
}

pub(super) fn check_tools() -> Result<(), Unavailable> {
    for (tool, arg) in [
        ("ip", "-V"),
        ("unshare", "--version"),
        ("mount", "--version"),
    ] {
        let ok = Command::new(tool)
            .arg(arg)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            return Err(Unavailable(format!(
                "`{tool}` is missing (install iproute2 / util-linux / mount)"
            )));
        }
    }
    if !nix::unistd::geteuid().is_root() {
        return Err(Unavailable(
            "network namespaces need root (this test runs as another user)".into(),
        ));
    }
    Ok(())
}

/// Moves this thread into network namespace `netns`.
pub(super) fn enter(netns: &str) {
    let path = format!("/run/netns/{netns}");
    let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("open {path}: {e}"));
    nix::sched::setns(&file, nix::sched::CloneFlags::CLONE_NEWNET)
        .unwrap_or_else(|e| panic!("setns {path}: {e}"));
}
