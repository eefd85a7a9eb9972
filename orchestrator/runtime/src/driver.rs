//! The orchestrator's round driver: one lock-step round after another (docs/model.md §3), from
//! the agents' hellos to the end of the run. [`RoundDriver`](crate::driver::RoundDriver) holds the round's context; each
//! round draws the pair ([`Scheduler`](crate::scheduler::Scheduler)), sends the three commands with the world's true
//! positions, waits for the pair's reports while watching for crashes, hangs and Ctrl-C, lets
//! the [`World`](crate::world::World) check and apply them, and records the round.

use super::fleet::{Fault, Fleet};
use super::options::LaunchOptions;
use super::record::RoundLog;
use super::record::RoundRecord;
use super::scheduler::Scheduler;
use super::summary::{EndEvent, RunOutcome};
use super::world::{World, WorldError};
use broker_free_ipc::{ReceiveError, SendError};
use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_orchestrator::RoundReport;
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::ports::{AsyncOrchestratorPorts, OrchestratorPorts};
use swarm_protocol::seeds::round_seed;
use swarm_scenario::OnUnsafe;

/// How the rounds ended.
#[derive(Debug)]
pub struct LoopEnd {
    pub(super) outcome: RunOutcome,
    pub(super) message: String,
    pub(super) failed_agent: Option<u32>,
    pub(super) failed_status: Option<String>,
    /// Round and simulated seconds at the first convergence.
    pub(super) converged_at: Option<(u64, f64)>,
    /// The round that ended the run as `unsafe`, `held` or `diverged`.
    pub(super) event: Option<EndEvent>,
    /// What an `async` run adds to the summary.
    pub(super) async_stats: Option<Box<super::summary::AsyncStats>>,
}

impl LoopEnd {
    pub(super) fn new(outcome: RunOutcome, message: impl Into<String>) -> Self {
        Self {
            outcome,
            message: message.into(),
            failed_agent: None,
            failed_status: None,
            converged_at: None,
            event: None,
            async_stats: None,
        }
    }

    fn with_event(mut self, event: EndEvent) -> Self {
        self.event = Some(event);
        self
    }
}

/// What every round of one run needs (options, ports, supervisor, world, log), borrowed from
/// the launch for as long as the rounds go on.
pub struct RoundDriver<'a> {
    pub(super) opts: &'a LaunchOptions,
    pub(super) ports: &'a OrchestratorPorts,
    /// Where the agents run: watched for agents that exited and for lost hosts.
    pub(super) fleet: &'a mut dyn Fleet,
    pub(super) world: &'a mut World,
    pub(super) log: &'a mut RoundLog,
    pub(super) interrupt: &'a AtomicBool,
    /// The agents' log folder (a crash message quotes the end of the agent's log).
    pub(super) logs: &'a Path,
    /// The `async` schedule's port (`None`: lock-step rounds).
    pub(super) async_ports: Option<&'a AsyncOrchestratorPorts>,
}

/// What waiting for the round's reports gave.
enum Wait {
    /// Two reports per pair, in the order of the round's pairs.
    Got(Vec<RoundReport>),
    End(LoopEnd),
}

impl RoundDriver<'_> {
    /// An agent that exited (on this machine or on a host) or a lost host, as the end of the
    /// run in `round` (`during round N`; the caller rewords it for start-up and `async`).
    pub(super) fn failure(&mut self, round: u64) -> Option<LoopEnd> {
        let fault = self.fleet.fault()?;
        Some(fault_end(fault, round, self.logs))
    }

    /// Waits until every agent `0..=N` said hello; `Some` when the start failed.
    pub(super) fn wait_for_hellos(&mut self) -> Option<LoopEnd> {
        let timeout = self.opts.startup_timeout;
        let deadline = Instant::now() + timeout;
        let mut ready = vec![false; self.world.followers() + 1];
        while ready.iter().any(|r| !r) {
            if self.interrupt.load(Ordering::Relaxed) {
                return Some(LoopEnd::new(
                    RunOutcome::Interrupted,
                    "interrupted during start-up",
                ));
            }
            if let Some(mut e) = self.failure(0) {
                e.outcome = RunOutcome::StartupFailed;
                e.message = e.message.replace("during round 0", "during start-up");
                return Some(e);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let missing: Vec<usize> = (0..ready.len()).filter(|i| !ready[*i]).collect();
                return Some(LoopEnd::new(
                    RunOutcome::StartupFailed,
                    format!("agents {missing:?} did not start within {timeout:?}"),
                ));
            }
            match self
                .ports
                .hellos
                .recv_timeout(left.min(Duration::from_millis(50)))
            {
                Ok(Some(h)) if (h.agent as usize) < ready.len() => ready[h.agent as usize] = true,
                Ok(_) => {}
                Err(_) if self.interrupt.load(Ordering::Relaxed) => {
                    return Some(LoopEnd::new(
                        RunOutcome::Interrupted,
                        "interrupted during start-up",
                    ));
                }
                Err(e) => {
                    return Some(LoopEnd::new(
                        RunOutcome::Error,
                        format!("receiving hellos failed: {e}"),
                    ));
                }
            }
        }
        None
    }

    /// Runs the rounds to the end. A failure that coincides with a Ctrl-C (an iceoryx2 send or
    /// wait cut short by the signal) is an interruption, not an error.
    pub(super) fn run(&mut self) -> LoopEnd {
        let mut converged_at = None;
        let mut end = match self.async_ports {
            Some(ports) => self.run_async(ports),
            None => self.rounds(&mut converged_at),
        };
        end.converged_at = end.converged_at.or(converged_at);
        if !matches!(end.outcome, RunOutcome::Error) {
            return end;
        }
        // The signal cuts the wait short (iceoryx2 reports `InterruptSignal`) before the Ctrl-C
        // handler's thread has set the flag: give it a moment.
        let deadline = Instant::now() + Duration::from_millis(250);
        while !self.interrupt.load(Ordering::SeqCst) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        if self.interrupt.load(Ordering::SeqCst) {
            // Said as the loop says it when it sees the flag first, not as the wait's error.
            let message = match (
                &end.async_stats,
                end.message.split_once(": receiving failed"),
            ) {
                (Some(a), _) => format!("interrupted after update {}", a.updates),
                (None, Some((round, _))) => format!("interrupted during {round}"),
                (None, None) => format!("interrupted ({})", end.message),
            };
            let mut e = LoopEnd::new(RunOutcome::Interrupted, message);
            e.converged_at = end.converged_at;
            e.async_stats = end.async_stats;
            return e;
        }
        end
    }

    fn rounds(&mut self, converged_at: &mut Option<(u64, f64)>) -> LoopEnd {
        let s = &self.opts.scenario;
        let n = self.world.followers() as u32;
        let mut scheduler = Scheduler::new(s.seed, n);
        let timeout = Duration::from_millis(s.run.round_timeout_ms.max(1));
        let budget = self.opts.rounds.unwrap_or(s.run.max_rounds);
        let mut live = Live::new(self.opts.live, budget);
        let mut failed_streak = 0u64;
        if self.world.converged() && self.opts.rounds.is_none() {
            *converged_at = Some((0, 0.0));
            return LoopEnd::new(
                RunOutcome::Converged,
                "converged: the initial state is the target",
            );
        }
        for round in 1..=budget {
            if self.interrupt.load(Ordering::Relaxed) {
                return LoopEnd::new(
                    RunOutcome::Interrupted,
                    format!("interrupted before round {round}"),
                );
            }
            let los = scheduler.next_set(s.run.schedule);
            let lo = los[0];
            let span = tracing::info_span!("round", round, lo, pairs = los.len()).entered();
            if let Err(e) = self.send_round(round, round_seed(s.seed, round), &los) {
                if let Some(end) = self.failure(round) {
                    return end;
                }
                return LoopEnd::new(
                    RunOutcome::Error,
                    format!("round {round}: sending failed: {e}"),
                );
            }
            let reports = match self.wait_reports(round, &los, timeout) {
                Ok(Wait::Got(r)) => r,
                Ok(Wait::End(e)) => return e,
                Err(e) => {
                    return LoopEnd::new(
                        RunOutcome::Error,
                        format!("round {round}: receiving failed: {e}"),
                    );
                }
            };
            let record = {
                let _m = tracing::info_span!("monitor", round).entered();
                let lows: Vec<usize> = los.iter().map(|&l| l as usize).collect();
                let refs: Vec<&RoundReport> = reports.iter().collect();
                match self.world.apply_set(round, &lows, &refs) {
                    Ok(r) => r,
                    Err(e @ (WorldError::Law { .. } | WorldError::UnexpectedReport { .. })) => {
                        return LoopEnd::new(RunOutcome::Error, format!("monitor: {e}"));
                    }
                }
            };
            drop(span);
            if let Err(e) = self.log.write(&record) {
                return LoopEnd::new(RunOutcome::Error, format!("recording failed: {e}"));
            }
            if let Some(end) = self.guard(&record, &mut failed_streak) {
                live.finish(round, self.world, &end.message);
                return end;
            }
            live.update(round, self.world);
            if record.converged && converged_at.is_none() {
                *converged_at = Some((round, self.world.sim_time_s()));
                if self.opts.rounds.is_none() {
                    let end = LoopEnd::new(
                        RunOutcome::Converged,
                        format!("converged after {round} rounds"),
                    );
                    live.finish(round, self.world, &end.message);
                    return end;
                }
            }
        }
        live.finish(budget, self.world, "round budget spent");
        match self.opts.rounds {
            Some(r) => LoopEnd::new(RunOutcome::RoundsDone, format!("ran {r} rounds")),
            None => LoopEnd::new(
                RunOutcome::NotConverged,
                format!("did not converge within {budget} rounds (run.max_rounds)"),
            ),
        }
    }

    /// The end of the run that `record` calls for, if any: its first round outside the safe set
    /// under `run.on_unsafe = "stop" | "hold"`, a relative distance beyond the geofence, or
    /// `run.max_failed_rounds` rounds in a row without a successful estimate (counted in
    /// `failed_streak`).
    fn guard(&self, record: &RoundRecord, failed_streak: &mut u64) -> Option<LoopEnd> {
        let s = &self.opts.scenario;
        let (round, pair, c) = (record.round, record.pair, &record.clearance);
        let event = |bound, distance_m| EndEvent {
            round,
            pair,
            bound,
            distance_m,
        };
        if !record.safe && s.run.on_unsafe != OnUnsafe::Continue {
            let (bound, d) = if c.min_consecutive <= s.safety.d_min {
                ("d_min", c.min_consecutive)
            } else if c.max_consecutive >= s.safety.d_max {
                ("d_max", c.max_consecutive)
            } else {
                ("d_min", c.min_any)
            };
            let (outcome, what) = match s.run.on_unsafe {
                OnUnsafe::Hold => (RunOutcome::Held, "every drone holds its position"),
                _ => (RunOutcome::Unsafe, "stopped (run.on_unsafe = \"stop\")"),
            };
            let message = format!(
                "round {round} (pair {pair:?}) left the safe set: {d:.3} m against {bound} = {}; {what}",
                if bound == "d_max" {
                    s.safety.d_max
                } else {
                    s.safety.d_min
                }
            );
            return Some(LoopEnd::new(outcome, message).with_event(event(bound, Some(d))));
        }
        if c.max_consecutive > s.safety.geofence_m {
            let message = format!(
                "diverged in round {round} (pair {pair:?}): two consecutive agents {:.3} m apart, \
                 beyond the geofence of {} m (safety.geofence_m)",
                c.max_consecutive, s.safety.geofence_m
            );
            return Some(
                LoopEnd::new(RunOutcome::Diverged, message)
                    .with_event(event("geofence_m", Some(c.max_consecutive))),
            );
        }
        if record.movers.iter().all(|m| m.perceived.is_none()) {
            *failed_streak += 1;
        } else {
            *failed_streak = 0;
        }
        if *failed_streak >= s.run.max_failed_rounds {
            let message = format!(
                "diverged in round {round}: no estimate succeeded for {} rounds in a row \
                 (run.max_failed_rounds)",
                *failed_streak
            );
            return Some(
                LoopEnd::new(RunOutcome::Diverged, message)
                    .with_event(event("max_failed_rounds", None)),
            );
        }
        None
    }

    /// Sends round `round` of each pair `(lo, lo + 1)` of `los` to agents `lo - 1`, `lo`,
    /// `lo + 1` (the pairs of a round are three or more apart, so no agent gets two commands);
    /// every pair's agents start at once.
    fn send_round(&self, round: u64, seed: u64, los: &[u32]) -> Result<(), SendError> {
        for &lo in los {
            for k in [lo - 1, lo, lo + 1] {
                let cmd = self.world.command(round, seed, lo, k);
                self.ports.commands[k as usize].send(&Command::Round(cmd))?;
            }
        }
        Ok(())
    }

    /// Waits for the reports of `lo` and `lo + 1` of every pair of `los` for `round`, watching
    /// for exits and Ctrl-C.
    fn wait_reports(
        &mut self,
        round: u64,
        los: &[u32],
        timeout: Duration,
    ) -> Result<Wait, ReceiveError> {
        let deadline = Instant::now() + timeout;
        // The slot of each reporting agent: 2 j for the lower agent of pair j, 2 j + 1 for
        // the upper one.
        let expected: Vec<u32> = los.iter().flat_map(|&lo| [lo, lo + 1]).collect();
        let mut got: Vec<Option<RoundReport>> = vec![None; expected.len()];
        let mut left_to_get = expected.len();
        // Slices short enough to notice a crashed agent or Ctrl-C promptly; a report ends the
        // wait at once, so the slices cost nothing when all is well.
        let slice = Duration::from_millis(100);
        loop {
            if left_to_get == 0 {
                return Ok(Wait::Got(got.into_iter().flatten().collect()));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let missing: Vec<u32> = (0..expected.len())
                    .filter(|k| got[*k].is_none())
                    .map(|k| expected[k])
                    .collect();
                let mut e = LoopEnd::new(
                    RunOutcome::AgentHung,
                    format!(
                        "agent {} did not report round {round} within {} ms (still running: hung)",
                        missing[0],
                        timeout.as_millis()
                    ),
                );
                e.failed_agent = missing.first().copied();
                return Ok(Wait::End(e));
            }
            match self.ports.reports.recv_timeout(left.min(slice))? {
                Some(r) if r.round == round => {
                    if let Some(k) = expected.iter().position(|&a| a == r.agent)
                        && got[k].is_none()
                    {
                        got[k] = Some(r);
                        left_to_get -= 1;
                    }
                    continue;
                }
                Some(_) => continue,
                None => {}
            }
            if let Some(end) = self.failure(round) {
                return Ok(Wait::End(end));
            }
            if self.interrupt.load(Ordering::Relaxed) {
                return Ok(Wait::End(LoopEnd::new(
                    RunOutcome::Interrupted,
                    format!("interrupted in round {round}"),
                )));
            }
        }
    }
}

/// The end of the run for a fault of the fleet in `round`.
fn fault_end(fault: Fault, round: u64, logs: &Path) -> LoopEnd {
    match fault {
        Fault::AgentExited {
            agent,
            status,
            host: None,
        } => crashed(agent, status, round, logs),
        Fault::AgentExited {
            agent,
            status,
            host: Some(host),
        } => {
            let mut e = LoopEnd::new(
                RunOutcome::AgentCrashed,
                format!("agent {agent} on host {host} exited during round {round} with {status}"),
            );
            e.failed_agent = Some(agent);
            e.failed_status = Some(status);
            e
        }
        // The summary's message goes on with the host's agents and why it was lost.
        Fault::HostLost { host } => LoopEnd::new(
            RunOutcome::AgentCrashed,
            format!("host {host} was lost during round {round}"),
        ),
    }
}

/// The last lines of an agent's log, for error messages.
fn log_tail(logs: &Path, id: u32) -> String {
    let text = std::fs::read_to_string(logs.join(format!("agent-{id}.log"))).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines[lines.len().saturating_sub(3)..].join(" | ");
    if tail.is_empty() {
        String::new()
    } else {
        format!(" (its log: {tail})")
    }
}

/// The end of the run for agent `id` of this machine that exited with `st` in `round`.
pub(super) fn crashed(id: u32, st: String, round: u64, logs: &Path) -> LoopEnd {
    LoopEnd {
        outcome: RunOutcome::AgentCrashed,
        message: format!(
            "agent {id} exited during round {round} with {st}{}",
            log_tail(logs, id)
        ),
        failed_agent: Some(id),
        failed_status: Some(st),
        converged_at: None,
        event: None,
        async_stats: None,
    }
}

/// The live line of a launch on a terminal: a progress bar over the round budget (with its rate
/// and ETA) and the world's monitors; nothing when stderr is not a terminal or with `--quiet`.
struct Live {
    bar: Option<indicatif::ProgressBar>,
    last: Instant,
}

impl Live {
    fn new(enabled: bool, budget: u64) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(budget);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "round {pos}/{len} [{bar:24}] {per_sec} ETA {eta}  {msg}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar
        });
        Self {
            bar,
            last: Instant::now(),
        }
    }

    fn message(world: &World) -> String {
        let t = world.totals();
        format!(
            "z-spread {:>3}  contract violations {:>5}  safety violations {:>4}  skipped {:>5}  sim {:>8.1} s",
            world.z_spread(),
            t.contract_violations,
            t.safety_violations,
            t.skipped_rounds,
            world.sim_time_s()
        )
    }

    /// Moves the bar to `round`; the monitors are redrawn at most ten times a second.
    fn update(&mut self, round: u64, world: &World) {
        let Some(bar) = &self.bar else { return };
        bar.set_position(round);
        if self.last.elapsed() >= Duration::from_millis(100) {
            self.last = Instant::now();
            bar.set_message(Self::message(world));
        }
    }

    /// Leaves the bar at `round` with the monitors and why the run ended.
    fn finish(&mut self, round: u64, world: &World, why: &str) {
        if let Some(bar) = self.bar.take() {
            bar.set_position(round);
            bar.abandon_with_message(format!("{}  {why}", Self::message(world)));
        }
    }
}
