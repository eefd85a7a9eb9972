//! What the helper processes of the tests and benchmarks share: this crate's `ipc-peer` (the
//! second process of its own integration tests and benchmark) and `swarm-e2e`'s `host-peer` (the
//! process the tests between network-namespace hosts run on each host). Each is started by a
//! test with piped stdin and stdout and speaks the same line protocol:
//!
//! - the command line is `PROGRAM SUBCOMMAND [--key value | --flag]...` ([`Args`]); a key may
//!   be given more than once ([`Args::all`]), the last one counts for [`Args::get`];
//! - it prints a line (`ready`, a count, a result) with [`say`], flushed at once so that the
//!   test reading it line by line sees it;
//! - closing its stdin is the request to stop ([`stdin_closed`], [`wait_for_stdin_eof`]); a line
//!   written to it is a step ([`next_line`]);
//! - it exits 0, or 2 after printing `PROGRAM: error: ...` with every cause ([`exit`]).
//!
//! It lives here, not in either binary, because both need it and `swarm-e2e` already depends on
//! this crate (the other way round would make this crate's tests depend on the end-to-end tests).
//!
//! ```
//! use broker_free_ipc::peer::Args;
//!
//! let args = Args::parse_from(
//!     ["bridge", "--export", "a/b", "--export", "c/d", "--peers", "2", "--hold"],
//!     "bridge",
//!     &["hold"],
//! )
//! .unwrap();
//! assert_eq!(args.command(), "bridge");
//! assert_eq!(args.all("export"), ["a/b", "c/d"]);
//! assert_eq!(args.get::<usize>("peers", None).unwrap(), 2);
//! assert!(args.flag("hold") && !args.has("listen"));
//! ```

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The error of a peer's subcommand.
pub type BoxError = Box<dyn std::error::Error>;

/// A peer's command line: its subcommand, `--key value` pairs (a key may repeat) and the
/// `--flag`s it declared as taking no value.
#[derive(Debug, Clone)]
pub struct Args {
    command: String,
    kv: HashMap<String, Vec<String>>,
    flags: Vec<String>,
}

impl Args {
    /// This process's arguments; `subcommands` (their names, for the error without one) and
    /// `flags` (the keys that take no value) as in [`Args::parse_from`].
    pub fn parse(subcommands: &str, flags: &[&str]) -> Result<Self, BoxError> {
        Self::parse_from(std::env::args().skip(1), subcommands, flags)
    }

    /// `args` (without the program name): the subcommand, then `--key value` pairs and the
    /// `--flag`s named in `flags`.
    pub fn parse_from<I, S>(args: I, subcommands: &str, flags: &[&str]) -> Result<Self, BoxError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut it = args.into_iter().map(Into::into);
        let command = it
            .next()
            .ok_or(format!("missing subcommand ({subcommands})"))?;
        let (mut kv, mut set): (HashMap<String, Vec<String>>, Vec<String>) = Default::default();
        let rest: Vec<String> = it.collect();
        let mut i = 0;
        while i < rest.len() {
            let key = rest[i]
                .strip_prefix("--")
                .ok_or_else(|| format!("unexpected argument {:?}", rest[i]))?
                .to_owned();
            if flags.contains(&key.as_str()) {
                set.push(key);
                i += 1;
            } else {
                let value = rest
                    .get(i + 1)
                    .ok_or_else(|| format!("--{key} needs a value"))?;
                kv.entry(key).or_default().push(value.clone());
                i += 2;
            }
        }
        Ok(Self {
            command,
            kv,
            flags: set,
        })
    }

    /// The subcommand.
    pub fn command(&self) -> &str {
        &self.command
    }

    /// The value of `--key` (the last one given) parsed, else `default`, else an error naming
    /// the key.
    pub fn get<T: std::str::FromStr>(&self, key: &str, default: Option<T>) -> Result<T, BoxError>
    where
        T::Err: std::fmt::Display,
    {
        match (self.last(key), default) {
            (Some(v), _) => v.parse().map_err(|e| format!("--{key} {v:?}: {e}").into()),
            (None, Some(d)) => Ok(d),
            (None, None) => Err(format!("missing --{key}").into()),
        }
    }

    /// The last value of `--key`, if given.
    pub fn last(&self, key: &str) -> Option<&str> {
        self.kv.get(key).and_then(|v| v.last()).map(String::as_str)
    }

    /// Every value of `--key`, in order.
    pub fn all(&self, key: &str) -> Vec<String> {
        self.kv.get(key).cloned().unwrap_or_default()
    }

    /// Whether `--key` was given (with a value).
    pub fn has(&self, key: &str) -> bool {
        self.kv.contains_key(key)
    }

    /// Whether the flag `--name` was given.
    pub fn flag(&self, name: &str) -> bool {
        self.flags.iter().any(|f| f == name)
    }

    /// The error of a subcommand that is not one of `subcommands`.
    pub fn unknown(&self, subcommands: &str) -> BoxError {
        format!("unknown subcommand {:?} ({subcommands})", self.command).into()
    }
}

/// Prints `line` on stdout and flushes it (the test reads stdout line by line as it comes).
pub fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Blocks until stdin closes (the parent's way to stop this process).
pub fn wait_for_stdin_eof() {
    for line in std::io::stdin().lock().lines() {
        if line.is_err() {
            break;
        }
    }
}

/// A flag set when stdin closes, watched by a thread of its own.
pub fn stdin_closed() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    std::thread::spawn(move || {
        wait_for_stdin_eof();
        f.store(true, Ordering::Relaxed);
    });
    flag
}

/// Blocks until the test writes a line (`true`) or closes stdin (`false`).
pub fn next_line() -> bool {
    let mut line = String::new();
    matches!(std::io::stdin().lock().read_line(&mut line), Ok(n) if n > 0)
}

/// The exit of peer `program` after `result`: 0, or 2 after printing `PROGRAM: error: E: CAUSE:
/// ...` on stderr.
pub fn exit(program: &str, result: Result<(), BoxError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut msg = format!("{program}: error: {e}");
            let mut source = e.source();
            while let Some(s) = source {
                msg.push_str(&format!(": {s}"));
                source = s.source();
            }
            eprintln!("{msg}");
            ExitCode::from(2)
        }
    }
}
