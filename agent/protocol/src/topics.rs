//! Every topic of a run and the one message type it carries, named here and nowhere else.
//!
//! A [`Route`](crate::topics::Route) pairs a transport [`Topic`](broker_free_ipc::Topic) with its message type and its limits, so a publisher
//! and a subscriber of the same route can only disagree at compile time. Service names are
//! `swarm/<run>/<path>`, the path read by direction: `o2a/` orchestrator to agent, `a2a/` agent
//! to agent, `a2o/` agent to orchestrator.

use crate::agent_to_agent::{FeatureChunk, GossipExchange, MAX_FEATURE_CHUNKS};
use crate::agent_to_orchestrator::{Hello, RoundReport};
use crate::gossip::{AsyncReport, PeerMessage};
use crate::orchestrator_to_agent::Command;
use broker_free_ipc::{Message, Qos, Topic};
use std::marker::PhantomData;

/// The largest number of followers a run supports on one host (the leader is one more agent).
///
/// iceoryx2 itself has no such limit: every service's limits are configuration, and the topics
/// every agent shares ([`reports`], [`hellos`]) are sized from the run's follower count. This
/// bound is what has been measured to start, run and stop cleanly on one host (guide, docs/guide/src/performance.md, "Scale on one host").
pub const MAX_FOLLOWERS: usize = 256;

/// The most agents one host runs in a launch over several hosts (`swarm launch --hosts`): the
/// one-host bound, [`MAX_FOLLOWERS`] followers and the leader.
pub const MAX_AGENTS_PER_HOST: usize = MAX_FOLLOWERS + 1;

/// The largest number of followers a launch over several hosts supports (4 hosts of
/// [`MAX_AGENTS_PER_HOST`] agents have been measured to start, run and stop cleanly).
pub const MAX_FOLLOWERS_OVER_HOSTS: usize = 1024;

/// Processes besides the agents that may join a run (orchestrator, viewers, tools).
const EXTRA_PROCESSES: usize = 4;

/// Limits of a topic that every agent of a run of `followers` followers publishes to and a few
/// processes (the orchestrator, viewers, tools) read: one publisher and one node per agent, and
/// a buffer that holds a message from every agent (every hello of the start-up may arrive before
/// the orchestrator reads the first).
///
/// Only the readers are few: an iceoryx2 publisher's memory grows with `max_subscribers ×
/// buffer`, so sizing the readers from N as well would make the memory of the run grow as N³.
pub fn many_to_many(followers: u32) -> Qos {
    let agents = followers as usize + 1;
    Qos {
        max_publishers: agents + EXTRA_PROCESSES,
        max_subscribers: EXTRA_PROCESSES,
        max_nodes: agents + EXTRA_PROCESSES,
        buffer: (2 * agents).max(64),
    }
}

/// Limits of a topic with one sender and a few readers (one agent's gossip or commands).
const ONE_TO_FEW: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 8,
    max_nodes: 10,
    buffer: 16,
};

/// A topic and the type of its messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Route<T: Message> {
    topic: Topic,
    qos: Qos,
    message: PhantomData<fn() -> T>,
}

impl<T: Message> Route<T> {
    fn new(path: String, qos: Qos) -> Self {
        Self {
            topic: Topic::new(&path).expect("topic paths made here are valid"),
            qos,
            message: PhantomData,
        }
    }

    /// The topic path (without `swarm/<run>/`) a [`broker_free_ipc::Transport`] opens.
    pub fn topic(&self) -> &Topic {
        &self.topic
    }

    /// The topic's limits (every process opens it with the same).
    pub fn qos(&self) -> Qos {
        self.qos
    }
}

/// Orchestrator to agent `agent`: its commands.
pub fn command(agent: u32) -> Route<Command> {
    Route::new(format!("o2a/command/agent-{agent}"), ONE_TO_FEW)
}

/// Agent `sender` to its partner of the round: its gossip.
pub fn gossip(sender: u32) -> Route<GossipExchange> {
    Route::new(format!("a2a/gossip/from-{sender}"), ONE_TO_FEW)
}

/// Limits of an agent's peer topic (`async`): its two neighbours read it, and a burst of
/// requests and answers of two gossips fits in its buffer.
const PEER: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 8,
    max_nodes: 10,
    buffer: 64,
};

/// Agent `sender` to its two neighbours (`async`): lock protocol, captures, exchanges.
pub fn peer(sender: u32) -> Route<PeerMessage> {
    Route::new(format!("a2a/peer/from-{sender}"), PEER)
}

/// Every agent of an `async` run of `followers` followers to the orchestrator: position
/// queries, dropped ticks and gossip reports.
pub fn async_reports(followers: u32) -> Route<AsyncReport> {
    let mut qos = many_to_many(followers);
    // Each agent may have a query, a contention and a report in flight at once.
    qos.buffer = qos.buffer.max(4 * (followers as usize + 1));
    Route::new("a2o/async".to_owned(), qos)
}

/// Every mover of a run of `followers` followers to the orchestrator: the round reports.
pub fn reports(followers: u32) -> Route<RoundReport> {
    Route::new("a2o/report".to_owned(), many_to_many(followers))
}

/// Every agent of a run of `followers` followers to the orchestrator: ready.
pub fn hellos(followers: u32) -> Route<Hello> {
    Route::new("a2o/hello".to_owned(), many_to_many(followers))
}

/// Limits of an agent's feature topic: one sender, its successor's host bridge reads it, and
/// the buffer holds a whole packet of the largest size and then some.
const FEATURES: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 4,
    max_nodes: 8,
    buffer: MAX_FEATURE_CHUNKS as usize + 8,
};

/// Agent `agent` to its successor on another host (`vision`): its frame's keypoints and
/// descriptors, in chunks, instead of the frame.
pub fn features(agent: u32) -> Route<FeatureChunk> {
    Route::new(format!("a2a/features/from-{agent}"), FEATURES)
}

/// The frames agent `agent` captures, read by its successor (and viewers).
pub fn frames(agent: u32) -> Topic {
    Topic::new(&format!("frames/agent-{agent}")).expect("topic paths made here are valid")
}

/// The iceoryx2 node name of agent `agent`.
pub fn agent_node(agent: u32) -> String {
    format!("agent-{agent}")
}

/// The iceoryx2 node name the orchestrator opens the run as.
pub const ORCHESTRATOR_NODE: &str = "orchestrator";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_agents_topics_are_distinct_and_valid() {
        let mut seen = std::collections::HashSet::new();
        for id in 0..=MAX_FOLLOWERS as u32 {
            assert!(seen.insert(command(id).topic().as_str().to_owned()));
            assert!(seen.insert(gossip(id).topic().as_str().to_owned()));
            assert!(seen.insert(frames(id).as_str().to_owned()));
            assert!(seen.insert(peer(id).topic().as_str().to_owned()));
        }
        assert!(seen.insert(reports(8).topic().as_str().to_owned()));
        assert!(seen.insert(hellos(8).topic().as_str().to_owned()));
        assert!(seen.insert(async_reports(8).topic().as_str().to_owned()));
    }

    #[test]
    fn the_shared_topics_have_a_publisher_a_node_and_a_buffered_message_for_every_agent() {
        for followers in [2u32, 63, 64, 200, MAX_FOLLOWERS as u32] {
            let agents = followers as usize + 1;
            for qos in [reports(followers).qos(), hellos(followers).qos()] {
                assert!(qos.max_publishers > agents, "{followers}: {qos:?}");
                assert!(qos.max_nodes > agents, "{followers}: {qos:?}");
                assert!(qos.buffer >= agents, "{followers}: {qos:?}");
                assert_eq!(qos.max_subscribers, EXTRA_PROCESSES, "{followers}: {qos:?}");
            }
        }
    }
}
