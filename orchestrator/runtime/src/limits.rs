//! The open-file limits a run over hosts needs. A `swarm host` holds about 28 file descriptors
//! per agent it runs (1,853 for 65 agents) (each agent's command topic: its own iceoryx2 node for the thread-safe
//! publisher of the forwarding from Zenoh, the shared memory of its ports, the stop publisher);
//! 256 agents need about 7,300, more than a common default soft limit of 1,024, where iceoryx2
//! fails mid-set-up with a bare `NodeListFailure::InternalError`. The launch sends every
//! agent's commands on Zenoh itself and holds few descriptors per agent (100 in all for 129
//! agents over 2 hosts, measured by `benchmarks/scale_hosts.sh`; docs/guide/src/performance.md,
//! "Scale over hosts"): it used to hold ~22 per agent, with an iceoryx2 topic and a forwarding thread per agent, so 1,025 agents did
//! not fit this machine's limit of 20,000. Both raise their limit first; the launch refuses
//! with the numbers when it cannot.

/// File descriptors `swarm host` needs for `agents` agents (a margin above the measured ~28 per
/// agent, plus its own).
pub fn open_files_needed_by_host(agents: u64) -> u64 {
    32 * agents + 256
}

/// File descriptors a launch over hosts needs for `agents` agents (a margin above what it
/// holds per agent, plus its own: its Zenoh session, its node, the bridges of the hellos and
/// reports, the run's files).
pub fn open_files_needed_over_hosts(agents: u64) -> u64 {
    4 * agents + 512
}

/// Raises this process's soft limit on open files (`RLIMIT_NOFILE`) towards `want`: up to the
/// hard limit, and beyond it where the process may (root). Returns the soft limit in force
/// afterwards; `Err` if the limit cannot be read.
pub fn raise_open_files(want: u64) -> Result<u64, nix::Error> {
    use nix::sys::resource::{Resource, getrlimit, setrlimit};
    let (soft, hard) = getrlimit(Resource::RLIMIT_NOFILE)?;
    if soft >= want {
        return Ok(soft);
    }
    if want > hard && setrlimit(Resource::RLIMIT_NOFILE, want, want).is_ok() {
        return Ok(want);
    }
    let target = want.min(hard);
    match setrlimit(Resource::RLIMIT_NOFILE, target, hard) {
        Ok(()) => Ok(target),
        Err(_) => Ok(soft),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_soft_limit_rises_to_what_is_asked_within_the_hard_limit() {
        use nix::sys::resource::{Resource, getrlimit};
        let (soft, hard) = getrlimit(Resource::RLIMIT_NOFILE).unwrap();
        // Asking for less than the current soft limit changes nothing.
        assert_eq!(raise_open_files(soft.min(16)).unwrap(), soft);
        let want = hard.min(soft.saturating_add(8));
        let got = raise_open_files(want).unwrap();
        assert!(got >= want, "asked for {want}, soft limit now {got}");
        assert_eq!(getrlimit(Resource::RLIMIT_NOFILE).unwrap().0, got);
    }

    #[test]
    fn the_needs_grow_with_the_agents_and_1025_agents_fit_a_20000_limit() {
        // A host of 65 agents held 1,853 descriptors; a launch of 129 agents over 2 hosts
        // 100 (2,805 when it forwarded every command topic itself).
        assert!(open_files_needed_by_host(65) > 1_853);
        assert!(open_files_needed_over_hosts(129) > 100);
        assert!(open_files_needed_by_host(256) < 20_000);
        assert!(open_files_needed_over_hosts(1_025) < 20_000);
        assert!(open_files_needed_over_hosts(2) < 1_024);
        assert!(open_files_needed_over_hosts(1_025) > open_files_needed_over_hosts(513));
    }
}
