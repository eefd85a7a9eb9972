//! Every name this crate puts into shared memory, derived from one validated [`RunId`].
//!
//! Two runs with different run ids never share a file, a shared-memory segment or a service:
//! the iceoryx2 file prefix (`sw_<run>_`) and every service name (`swarm/<run>/...`) are made
//! here and nowhere else. A run id may not contain `_`, so the prefix of one run is never a
//! prefix of another run's.

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString, ServiceName};

/// The longest run id accepted, in bytes.
pub const MAX_RUN_ID_LEN: usize = 48;

/// A validated run id: 1 to [`MAX_RUN_ID_LEN`] ASCII letters, digits or `-`, not starting with `-`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(String);

/// Why a string is not a valid [`RunId`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RunIdError {
    /// The run id is the empty string; it needs at least one character.
    #[error("run id is empty; expected 1 to {MAX_RUN_ID_LEN} characters of [A-Za-z0-9-]")]
    Empty,
    /// The run id is longer than [`MAX_RUN_ID_LEN`].
    #[error("run id {value:?} is {len} bytes long; at most {MAX_RUN_ID_LEN} are allowed")]
    TooLong {
        /// The value as given, so the message can quote it.
        value: String,
        /// Its length in bytes.
        len: usize,
    },
    /// The run id contains a character outside `[A-Za-z0-9-]`.
    #[error(
        "run id {value:?} contains {bad:?} at byte {position}; only ASCII letters, digits and '-' are allowed"
    )]
    InvalidCharacter {
        /// The value as given, so the message can quote it.
        value: String,
        /// The first character outside `[A-Za-z0-9-]` (a `_` would break prefix isolation).
        bad: char,
        /// Byte offset of `bad` in `value`.
        position: usize,
    },
    /// The run id starts with `-` (it would look like a command-line flag).
    #[error("run id {value:?} starts with '-'")]
    LeadingDash {
        /// The value as given, so the message can quote it.
        value: String,
    },
}

impl RunId {
    /// Validates `value` as a run id.
    pub fn new(value: &str) -> Result<Self, RunIdError> {
        if value.is_empty() {
            return Err(RunIdError::Empty);
        }
        if value.len() > MAX_RUN_ID_LEN {
            return Err(RunIdError::TooLong {
                value: value.to_owned(),
                len: value.len(),
            });
        }
        if let Some((position, bad)) = value
            .char_indices()
            .find(|(_, c)| !(c.is_ascii_alphanumeric() || *c == '-'))
        {
            return Err(RunIdError::InvalidCharacter {
                value: value.to_owned(),
                bad,
                position,
            });
        }
        if value.starts_with('-') {
            return Err(RunIdError::LeadingDash {
                value: value.to_owned(),
            });
        }
        Ok(Self(value.to_owned()))
    }

    /// A fresh run id that no other run on this machine uses: `<tag>-<pid>-<nanos>-<counter>`.
    /// `tag` is sanitised (characters outside `[A-Za-z0-9-]` become `-`, cut to 16 bytes).
    pub fn unique(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let mut clean: String = tag
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .take(16)
            .collect();
        if clean.is_empty() || clean.starts_with('-') {
            clean.insert(0, 'r');
        }
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        Self(format!("{clean}-{}-{nanos:x}-{n}", std::process::id()))
    }

    /// The run id as validated, the `<run>` in `swarm/<run>/...` and in `sw_<run>_`.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 file prefix of this run: `sw_<run>_`.
    pub fn iceoryx_prefix(&self) -> String {
        format!("sw_{}_", self.0)
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for RunId {
    type Err = RunIdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// A name could not be turned into an iceoryx2 name (it is too long for iceoryx2's limits).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} {value:?} is not a valid iceoryx2 name ({reason})")]
pub struct NameError {
    /// Which kind of name was being made: `topic`, `service name`, `node name` or `iceoryx2
    /// prefix`.
    pub what: &'static str,
    /// The name as built or given, so the message can quote it.
    pub value: String,
    /// iceoryx2's error, debug-formatted (or this crate's rule, for a topic).
    pub reason: String,
}

/// How long opening a service waits for a concurrent creator (see [`iceoryx_config`]).
pub const CREATION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

/// The iceoryx2 configuration of a run: iceoryx2's defaults with the run's own file prefix, so
/// that nodes, services and shared memory of this run are invisible to every other run.
pub fn iceoryx_config(run: &RunId) -> Result<Config, NameError> {
    let prefix = run.iceoryx_prefix();
    let file_name = FileName::new(prefix.as_bytes()).map_err(|e| NameError {
        what: "iceoryx2 prefix",
        value: prefix.clone(),
        reason: format!("{e:?}"),
    })?;
    let mut config = Config::default();
    config.global.prefix = file_name;
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    // How long opening a service waits for another process that is still creating it. The
    // default 1 s is too short when hundreds of agents open their topics at once on two cores:
    // agent 173 of 257 gave up on its neighbour's gossip topic with `DoesNotExist` while the
    // neighbour was still creating it. A creator that died mid-creation is removed by the
    // dead-node clean-up, so the longer wait only ever delays an open, never hangs it.
    config.global.creation_timeout = CREATION_TIMEOUT;
    Ok(config)
}

/// A topic: the part of a service name after `swarm/<run>/`, e.g. `a2o/report`. A protocol
/// names each of its topics once; this type only checks the spelling.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Topic(String);

impl Topic {
    /// A topic path of `[A-Za-z0-9-/]`, not empty, not starting or ending with `/`.
    pub fn new(path: &str) -> Result<Self, NameError> {
        let ok = !path.is_empty()
            && !path.starts_with('/')
            && !path.ends_with('/')
            && path
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '/');
        if !ok {
            return Err(NameError {
                what: "topic",
                value: path.to_owned(),
                reason: "expected a path of [A-Za-z0-9-/], not empty, no leading or trailing '/'"
                    .to_owned(),
            });
        }
        Ok(Self(path.to_owned()))
    }

    /// The topic path as validated, without the `swarm/<run>/` a service name adds.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// The full service name string of `topic` in run `run`: `swarm/<run>/<topic>`.
pub fn service_name_string(run: &RunId, topic: &Topic) -> String {
    format!("swarm/{}/{}", run.as_str(), topic.as_str())
}

/// The iceoryx2 service name of `topic` in run `run`.
pub fn service_name(run: &RunId, topic: &Topic) -> Result<ServiceName, NameError> {
    let s = service_name_string(run, topic);
    ServiceName::new(&s).map_err(|e| NameError {
        what: "service name",
        value: s.clone(),
        reason: format!("{e:?}"),
    })
}

/// The iceoryx2 node name of a process of the run, e.g. `agent-3` or `orchestrator`.
pub fn node_name(role: &str) -> Result<iceoryx2::prelude::NodeName, NameError> {
    iceoryx2::prelude::NodeName::new(role).map_err(|e| NameError {
        what: "node name",
        value: role.to_owned(),
        reason: format!("{e:?}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valid_run_ids_are_accepted() {
        for s in [
            "a",
            "run-1",
            "Line8-2026",
            "x".repeat(MAX_RUN_ID_LEN).as_str(),
        ] {
            assert_eq!(RunId::new(s).map(|r| r.to_string()), Ok(s.to_owned()));
        }
    }

    #[test]
    fn invalid_run_ids_are_rejected_with_the_reason() {
        assert_eq!(RunId::new(""), Err(RunIdError::Empty));
        assert!(matches!(
            RunId::new(&"x".repeat(MAX_RUN_ID_LEN + 1)),
            Err(RunIdError::TooLong { len, .. }) if len == MAX_RUN_ID_LEN + 1
        ));
        assert!(matches!(
            RunId::new("a_b"),
            Err(RunIdError::InvalidCharacter {
                bad: '_',
                position: 1,
                ..
            })
        ));
        assert!(matches!(
            RunId::new("a/b"),
            Err(RunIdError::InvalidCharacter { bad: '/', .. })
        ));
        assert!(matches!(
            RunId::new("-a"),
            Err(RunIdError::LeadingDash { .. })
        ));
    }

    #[test]
    fn no_run_prefix_is_a_prefix_of_another_runs_prefix() {
        let a = RunId::new("a").map(|r| r.iceoryx_prefix());
        let ab = RunId::new("a-b").map(|r| r.iceoryx_prefix());
        let (Ok(a), Ok(ab)) = (a, ab) else {
            panic!("valid ids rejected")
        };
        assert!(!ab.starts_with(&a) && !a.starts_with(&ab));
    }

    #[test]
    fn unique_run_ids_are_valid_and_distinct() {
        let a = RunId::unique("test_x y");
        let b = RunId::unique("test_x y");
        assert_ne!(a, b);
        assert_eq!(RunId::new(a.as_str()).as_ref(), Ok(&a), "{a}");
    }

    #[test]
    fn service_names_contain_the_run_and_the_topic() {
        let run = RunId::new("r1").expect("valid");
        let topic = Topic::new("frames/camera-3").expect("valid");
        assert_eq!(
            service_name_string(&run, &topic),
            "swarm/r1/frames/camera-3"
        );
        assert_eq!(
            service_name(&run, &topic).expect("valid").as_str(),
            "swarm/r1/frames/camera-3"
        );
    }

    #[test]
    fn topics_outside_the_alphabet_or_with_empty_parts_at_the_ends_are_refused() {
        for bad in ["", "bad topic", "/a", "a/", "a_b", "ä"] {
            assert!(Topic::new(bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            Topic::new("a2o/heartbeat").map(|t| t.as_str().to_owned()),
            Ok("a2o/heartbeat".to_owned())
        );
    }
}
