//! The hosts' clocks: the offset of each estimated at registration, and the trace inputs
//! shifted onto this machine's clock.

use super::*;

/// How many clock exchanges the launch makes with each host at registration.
pub const CLOCK_EXCHANGES: usize = 8;

impl RemoteRun {
    /// The trace inputs of the hosts' agents (after [`RemoteRun::stop`]): each host's agent
    /// event files fetched to `<out>/hosts/<name>/trace/`, shifted by minus the host's clock
    /// offset, in trace process `2 + host index`; with the names of the processes
    /// (`host <name> ...`) and of the agents' tracks (`agent <id> (pid <pid>)`).
    pub fn trace_inputs(&self) -> TraceInputs {
        let mut t = TraceInputs::default();
        for (h, host) in self.plan.hosts.iter().enumerate() {
            let pid = 2 + h as u32;
            let dir = self.out_dir.join("hosts").join(&host.name).join("trace");
            let clock = self.clocks[h];
            let name = match clock {
                Some(c) => format!(
                    "host {} ({}; clock offset {:+.3} ms ± {:.3} ms, corrected)",
                    host.name,
                    host.endpoint,
                    c.offset_us / 1000.0,
                    c.rtt_us / 2000.0
                ),
                None => format!(
                    "host {} ({}; clock offset unknown, not corrected)",
                    host.name, host.endpoint
                ),
            };
            t.processes.push((pid, name));
            for &a in &host.agents {
                t.inputs.push(MergeInput {
                    path: dir.join(format!("agent-{a}.json")),
                    pid,
                    shift_us: -clock.map_or(0.0, |c| c.offset_us),
                });
                let os_pid = self
                    .pids
                    .iter()
                    .find(|(id, _)| *id == a)
                    .map_or(0, |(_, p)| *p);
                let role = if a == 0 { " (leader)" } else { "" };
                t.tracks
                    .push((pid, a + 1, format!("agent {a}{role} (pid {os_pid})")));
            }
        }
        t
    }
}

/// The trace inputs of a run over hosts ([`RemoteRun::trace_inputs`]), for
/// `swarm_protocol::trace::merge_from`.
#[derive(Debug, Default)]
pub struct TraceInputs {
    /// The event files.
    pub inputs: Vec<MergeInput>,
    /// `(pid, name)` of each host.
    pub processes: Vec<(u32, String)>,
    /// `(pid, tid, name)` of each agent.
    pub tracks: Vec<(u32, u32, String)>,
}

/// [`CLOCK_EXCHANGES`] clock queries to `host`, one after another; the estimate from the
/// fastest ([`crate::clock::estimate`]).
pub(super) fn estimate_clock(session: &zenoh::Session, host: &str) -> Option<ClockEstimate> {
    let key = control::clock_key(host);
    let mut exchanges = Vec::with_capacity(CLOCK_EXCHANGES);
    for _ in 0..CLOCK_EXCHANGES {
        let t0 = now_us();
        let reply = get_json::<ClockReply>(session, &key, None, Duration::from_secs(1));
        let t3 = now_us();
        if let Some(r) = reply {
            exchanges.push(Exchange {
                t0,
                t1: r.received_us,
                t2: r.replied_us,
                t3,
            });
        }
    }
    crate::clock::estimate(&exchanges)
}
