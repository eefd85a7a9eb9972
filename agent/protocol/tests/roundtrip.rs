//! Every message of the protocol crosses the transport unchanged on its own route, and the
//! agent's and the orchestrator's ports of one run find each other. Two nodes of one fresh run
//! in this process; the transport's two-process tests are in `broker-free-ipc`.

use std::time::Duration;

use broker_free_ipc::liveness;
use broker_free_ipc::{Message, Node, RunId};
use swarm_protocol::agent_to_agent::GossipExchange;
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, Hello, Miss, RoundReport, Stay};
use swarm_protocol::orchestrator_to_agent::{Command, RoundCommand};
use swarm_protocol::ports::{AgentPorts, OrchestratorPorts};
use swarm_protocol::topics::{self, Route};
use swarm_protocol::wire::{Maybe, WireCell};

/// Bound of every wait (generous: debug builds on a shared machine).
const PATIENCE: Duration = Duration::from_secs(10);

/// Removes the run's leftover segment when dropped (declare it before the run's `Node`s, so it
/// is dropped after them).
struct Tidy(RunId);

impl Drop for Tidy {
    fn drop(&mut self) {
        let _ = liveness::remove_run_leftovers(&self.0);
    }
}

/// Sends each of `messages` from one node of a fresh run on `route` and asserts that another
/// node of the run receives it unchanged, and nothing else.
fn round_trip<T: Message + PartialEq>(route: &Route<T>, messages: &[T]) {
    let run = RunId::unique("proto-rt");
    let _tidy = Tidy(run.clone());
    let sender = Node::open(&run, "sender").expect("open the sending node");
    let receiver = Node::open(&run, "receiver").expect("open the receiving node");
    let sub = receiver
        .subscriber::<T>(route.topic(), route.qos())
        .expect("subscriber");
    let publisher = sender
        .publisher::<T>(route.topic(), route.qos())
        .expect("publisher");
    for message in messages {
        assert_eq!(
            publisher.send(message).expect("send"),
            1,
            "{}: the subscriber is connected",
            route.topic().as_str()
        );
        assert_eq!(
            sub.recv_timeout(PATIENCE).expect("receive").as_ref(),
            Some(message),
            "{} did not cross {} unchanged",
            std::any::type_name::<T>(),
            route.topic().as_str()
        );
    }
    assert_eq!(
        sub.try_recv().expect("receive"),
        None,
        "nothing else arrived"
    );
}

fn round_command(truth: Maybe<[f64; 2]>) -> RoundCommand {
    RoundCommand {
        round: 12,
        seed: 0xfeed_beef_1234_5678,
        pair: [3, 4],
        position: [-1.5, 1e-9],
        truth,
        attitude: Maybe::Some([0.05, -0.1]),
        seen_shift: truth,
    }
}

#[test]
fn both_commands_cross_on_an_agents_command_route() {
    round_trip(
        &topics::command(4),
        &[
            Command::Round(round_command(Maybe::Some([4.0, -3.0]))),
            Command::Round(round_command(Maybe::None)),
            Command::Stop,
        ],
    );
}

#[test]
fn gossip_with_and_without_a_cell_crosses_on_the_senders_gossip_route() {
    let with = GossipExchange {
        round: 7,
        sender: 2,
        cell: Maybe::Some(WireCell { k: -2, s: 15 }),
        target: WireCell { k: 7, s: 1 },
    };
    let without = GossipExchange {
        round: 8,
        sender: 2,
        cell: Maybe::None,
        target: WireCell {
            k: i32::MIN,
            s: u32::MAX,
        },
    };
    round_trip(&topics::gossip(2), &[with, without]);
}

#[test]
fn every_estimate_and_action_of_a_round_report_crosses_on_the_report_route() {
    let estimates = [
        Estimate::Seen([5.25, -0.5]),
        Estimate::Missed(Miss::Dropout),
        Estimate::Missed(Miss::Failed),
        Estimate::Missed(Miss::FrameTimeout),
    ];
    let actions = [
        Action::Moved {
            to: WireCell { k: 3, s: 9 },
            by: [0.75, f64::MIN_POSITIVE],
        },
        Action::Stayed(Stay::NoEstimate),
        Action::Stayed(Stay::PartnerHasNoEstimate),
        Action::Stayed(Stay::GossipTimeout),
    ];
    let mut reports = Vec::new();
    for (i, estimate) in estimates.into_iter().enumerate() {
        for (j, action) in actions.into_iter().enumerate() {
            reports.push(RoundReport {
                round: 100 + i as u64,
                agent: j as u32,
                estimate,
                cell: match estimate {
                    Estimate::Seen(_) => Maybe::Some(WireCell { k: -1, s: 4 }),
                    Estimate::Missed(_) => Maybe::None,
                },
                action,
            });
        }
    }
    round_trip(&topics::reports(8), &reports);
}

#[test]
fn a_hello_crosses_on_the_hello_route() {
    round_trip(
        &topics::hellos(8),
        &[
            Hello {
                agent: 5,
                pid: 4242,
            },
            Hello {
                agent: 0,
                pid: u32::MAX,
            },
        ],
    );
}

#[test]
fn the_agents_and_the_orchestrators_ports_of_one_run_connect() {
    let (id, followers) = (2, 3);
    let run = RunId::unique("proto-rt");
    let _tidy = Tidy(run.clone());
    let orchestrator_node =
        Node::open(&run, topics::ORCHESTRATOR_NODE).expect("open the orchestrator's node");
    let agent_node = Node::open(&run, &topics::agent_node(id)).expect("open the agent's node");
    let orchestrator =
        OrchestratorPorts::open(&orchestrator_node, followers).expect("orchestrator ports");
    let agent = AgentPorts::open(&agent_node, id, followers).expect("agent ports");
    assert_eq!(orchestrator.commands.len(), followers as usize + 1);
    assert!(agent.gossip_from_prev.is_some() && agent.gossip_from_next.is_some());

    // a command to another agent is not this agent's; its own arrives
    orchestrator.commands[id as usize - 1]
        .send(&Command::Stop)
        .expect("send to agent 1");
    let command = Command::Round(round_command(Maybe::Some([1.0, 2.0])));
    orchestrator.commands[id as usize]
        .send(&command)
        .expect("send to agent 2");
    assert_eq!(
        agent.commands.recv_timeout(PATIENCE).expect("receive"),
        Some(command)
    );
    assert_eq!(agent.commands.try_recv().expect("receive"), None);

    let report = RoundReport {
        round: 1,
        agent: id,
        estimate: Estimate::Seen([1.0, 2.0]),
        cell: Maybe::Some(WireCell { k: 0, s: 1 }),
        action: Action::Moved {
            to: WireCell { k: 0, s: 2 },
            by: [0.5, -0.5],
        },
    };
    agent.reports.send(&report).expect("send report");
    assert_eq!(
        orchestrator
            .reports
            .recv_timeout(PATIENCE)
            .expect("receive"),
        Some(report)
    );

    let hello = Hello { agent: id, pid: 1 };
    agent.hello.send(&hello).expect("send hello");
    assert_eq!(
        orchestrator.hellos.recv_timeout(PATIENCE).expect("receive"),
        Some(hello)
    );
}
