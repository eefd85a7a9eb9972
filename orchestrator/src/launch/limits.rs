//! The open-file limit a launch needs. Every agent of a launch over hosts costs the launch about
//! 22 file descriptors (measured: 2,805 open in a launch of 129 agents over 2 hosts): its
//! command topic's forwarding thread with its own iceoryx2 node and subscriber, the shared
//! memory of its ports, its Zenoh bridge. 1,025 agents need more than the 20,000 this machine's
//! default allows, and a common default soft limit is 1,024: iceoryx2 then fails mid-set-up
//! with a bare `NodeListFailure::InternalError`. The launch raises its limit first, and
//! refuses with the numbers when it cannot.

/// File descriptors a launch over hosts needs for `agents` agents (a margin above the measured
/// ~22 per agent, plus the launch's own).
pub fn open_files_needed_over_hosts(agents: u64) -> u64 {
    24 * agents + 256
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
    fn the_need_grows_with_the_agents_and_covers_the_measured_cost() {
        // 2,805 descriptors were open in a launch of 129 agents over 2 hosts.
        assert!(open_files_needed_over_hosts(129) > 2_805);
        assert!(open_files_needed_over_hosts(1_025) > 20_000);
    }
}
