//! A `tracing` layer that records every closed span as a Chrome/Perfetto "complete" event
//! (`ph: "X"`), and the merge of several processes' event files into one trace.
//!
//! Timestamps are microseconds since the Unix epoch, so the files of different processes on one
//! machine line up on one timeline. Each process writes its own file at exit
//! ([`ChromeTrace::write`](crate::trace::ChromeTrace::write)); [`merge`](crate::trace::merge) joins them, one track (`tid`) per process.

use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};
use tracing::Subscriber;
use tracing::field::{Field, Visit};
use tracing::span::{Attributes, Id};
use tracing_subscriber::Layer;
use tracing_subscriber::layer::Context;
use tracing_subscriber::registry::LookupSpan;

/// The most events one process keeps (the rest are counted and dropped).
pub const MAX_EVENTS: usize = 4_000_000;

/// One span, as a Chrome trace event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceEvent {
    /// Span name (`capture`, `perceive`, ...).
    pub name: String,
    /// Always `"X"` (complete event) or `"M"` (metadata).
    pub ph: String,
    /// Start, microseconds since the Unix epoch.
    pub ts: f64,
    /// Duration, microseconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dur: Option<f64>,
    /// Process id in the trace (one for the whole swarm).
    pub pid: u32,
    /// Track: 0 the orchestrator, `1 + id` agent `id`.
    pub tid: u32,
    /// The span's fields (agent, round, ...).
    pub args: serde_json::Map<String, serde_json::Value>,
}

#[derive(Debug, Default)]
struct Shared {
    events: Vec<TraceEvent>,
    dropped: u64,
}

/// The recording layer and its buffer. Clone it to keep a handle for [`ChromeTrace::write`].
#[derive(Debug, Clone)]
pub struct ChromeTrace {
    tid: u32,
    shared: Arc<Mutex<Shared>>,
}

struct Timing {
    fields: serde_json::Map<String, serde_json::Value>,
    entered_us: Option<f64>,
}

struct FieldVisitor<'a>(&'a mut serde_json::Map<String, serde_json::Value>);

impl Visit for FieldVisitor<'_> {
    fn record_u64(&mut self, field: &Field, value: u64) {
        self.0.insert(field.name().to_owned(), value.into());
    }
    fn record_i64(&mut self, field: &Field, value: i64) {
        self.0.insert(field.name().to_owned(), value.into());
    }
    fn record_f64(&mut self, field: &Field, value: f64) {
        self.0.insert(field.name().to_owned(), value.into());
    }
    fn record_bool(&mut self, field: &Field, value: bool) {
        self.0.insert(field.name().to_owned(), value.into());
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        self.0.insert(field.name().to_owned(), value.into());
    }
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        self.0
            .insert(field.name().to_owned(), format!("{value:?}").into());
    }
}

/// The environment variable that makes a process read its clock off by this many microseconds
/// ([`now_us`]): a test aid that makes one machine behave like a host whose clock is off (the
/// processes a `swarm host` starts inherit it), to check that a trace across hosts corrects it.
pub const CLOCK_SKEW_ENV: &str = "SWARM_TEST_CLOCK_SKEW_US";

fn clock_skew_us() -> f64 {
    static SKEW: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *SKEW.get_or_init(|| match std::env::var(CLOCK_SKEW_ENV) {
        Err(_) => 0.0,
        Ok(v) if !crate::config::TEST_AIDS => {
            eprintln!(
                "{CLOCK_SKEW_ENV}={v:?}: a test aid, ignored in a release build (the clock is not skewed)"
            );
            0.0
        }
        Ok(v) => match v.trim().parse::<f64>() {
            Ok(s) if s.is_finite() => s,
            _ => {
                eprintln!(
                    "{CLOCK_SKEW_ENV}={v:?}: expected a finite number of microseconds; ignored"
                );
                0.0
            }
        },
    })
}

/// Microseconds since the Unix epoch (plus [`CLOCK_SKEW_ENV`] when it is set).
pub fn now_us() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64() * 1e6)
        .unwrap_or(0.0)
        + clock_skew_us()
}

impl ChromeTrace {
    /// A recorder for the track `tid` (0 = orchestrator, `1 + id` = agent `id`).
    pub fn new(tid: u32) -> Self {
        Self {
            tid,
            shared: Arc::new(Mutex::new(Shared::default())),
        }
    }

    /// Events recorded so far.
    pub fn len(&self) -> usize {
        self.shared.lock().map_or(0, |s| s.events.len())
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the recorded events as a JSON array to `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let shared = self
            .shared
            .lock()
            .map_err(|_| std::io::Error::other("trace buffer poisoned"))?;
        if shared.dropped > 0 {
            tracing::warn!(dropped = shared.dropped, "trace events dropped");
        }
        let text = serde_json::to_vec(&shared.events).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    }
}

impl<S> Layer<S> for ChromeTrace
where
    S: Subscriber + for<'a> LookupSpan<'a>,
{
    fn on_new_span(&self, attrs: &Attributes<'_>, id: &Id, ctx: Context<'_, S>) {
        let mut fields = serde_json::Map::new();
        attrs.record(&mut FieldVisitor(&mut fields));
        if let Some(span) = ctx.span(id) {
            span.extensions_mut().insert(Timing {
                fields,
                entered_us: None,
            });
        }
    }

    fn on_enter(&self, id: &Id, ctx: Context<'_, S>) {
        if let Some(span) = ctx.span(id)
            && let Some(t) = span.extensions_mut().get_mut::<Timing>()
        {
            t.entered_us = Some(now_us());
        }
    }

    fn on_exit(&self, id: &Id, ctx: Context<'_, S>) {
        let end = now_us();
        let Some(span) = ctx.span(id) else { return };
        let mut ext = span.extensions_mut();
        let Some(t) = ext.get_mut::<Timing>() else {
            return;
        };
        let Some(start) = t.entered_us.take() else {
            return;
        };
        let event = TraceEvent {
            name: span.name().to_owned(),
            ph: "X".to_owned(),
            ts: start,
            dur: Some(end - start),
            pid: 1,
            tid: self.tid,
            args: t.fields.clone(),
        };
        if let Ok(mut s) = self.shared.lock() {
            if s.events.len() < MAX_EVENTS {
                s.events.push(event);
            } else {
                s.dropped += 1;
            }
        }
    }
}

/// Merges per-process event files into one Chrome trace at `out`, naming the tracks
/// (`names`: `(tid, name)`). Missing or unreadable inputs are skipped and returned.
pub fn merge(
    inputs: &[std::path::PathBuf],
    names: &[(u32, String)],
    out: &Path,
) -> std::io::Result<Vec<std::path::PathBuf>> {
    let inputs: Vec<MergeInput> = inputs
        .iter()
        .map(|p| MergeInput {
            path: p.clone(),
            pid: 1,
            shift_us: 0.0,
        })
        .collect();
    let tracks: Vec<(u32, u32, String)> = names.iter().map(|(t, n)| (1, *t, n.clone())).collect();
    merge_from(&inputs, &[(1, "swarm".to_owned())], &tracks, out)
}

/// One event file of [`merge_from`].
#[derive(Debug, Clone, PartialEq)]
pub struct MergeInput {
    /// The file (a JSON array of [`TraceEvent`]s, as [`ChromeTrace::write`] writes it).
    pub path: std::path::PathBuf,
    /// The trace process (`pid`) its events are put in: one per host.
    pub pid: u32,
    /// Added to every timestamp: minus the clock offset of the machine that wrote the file.
    pub shift_us: f64,
}

/// Merges event files written on several machines into one Chrome trace at `out`: each file's
/// events are shifted by its `shift_us` (onto the launching machine's clock) and put in its
/// `pid`; `processes` names the pids (`(pid, name)`), `tracks` the tracks (`(pid, tid, name)`).
/// Missing or unreadable inputs are skipped and returned.
pub fn merge_from(
    inputs: &[MergeInput],
    processes: &[(u32, String)],
    tracks: &[(u32, u32, String)],
    out: &Path,
) -> std::io::Result<Vec<std::path::PathBuf>> {
    let mut events: Vec<TraceEvent> = Vec::new();
    let mut skipped = Vec::new();
    for input in inputs {
        match std::fs::read(&input.path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Vec<TraceEvent>>(&b).ok())
        {
            Some(e) => events.extend(e.into_iter().map(|mut e| {
                e.ts += input.shift_us;
                e.pid = input.pid;
                e
            })),
            None => skipped.push(input.path.clone()),
        }
    }
    events.sort_by(|a, b| a.ts.total_cmp(&b.ts));
    let mut all: Vec<serde_json::Value> =
        Vec::with_capacity(events.len() + 2 * (processes.len() + tracks.len()));
    for (pid, name) in processes {
        all.push(serde_json::json!({
            "name": "process_name", "ph": "M", "pid": pid, "tid": 0, "args": {"name": name}
        }));
        all.push(serde_json::json!({
            "name": "process_sort_index", "ph": "M", "pid": pid, "tid": 0, "args": {"sort_index": pid}
        }));
    }
    for (pid, tid, name) in tracks {
        all.push(serde_json::json!({
            "name": "thread_name", "ph": "M", "pid": pid, "tid": tid, "args": {"name": name}
        }));
        all.push(serde_json::json!({
            "name": "thread_sort_index", "ph": "M", "pid": pid, "tid": tid, "args": {"sort_index": tid}
        }));
    }
    for e in events {
        all.push(serde_json::to_value(e).map_err(std::io::Error::other)?);
    }
    let doc = serde_json::json!({ "traceEvents": all, "displayTimeUnit": "ms" });
    std::fs::write(
        out,
        serde_json::to_vec(&doc).map_err(std::io::Error::other)?,
    )?;
    Ok(skipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn closed_spans_become_complete_events_with_their_fields() {
        let trace = ChromeTrace::new(3);
        let subscriber = tracing_subscriber::registry().with(trace.clone());
        // The span stays open until the clock it reads has moved by at least 1 ms.
        let before = now_us();
        tracing::subscriber::with_default(subscriber, || {
            let _s = tracing::info_span!("perceive", agent = 2u32, round = 7u64).entered();
            let entered = now_us();
            while now_us() < entered + 1000.0 {
                std::hint::spin_loop();
            }
        });
        let after = now_us();
        let dir = std::env::temp_dir().join(format!("chrome-trace-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let one = dir.join("a.json");
        trace.write(&one).expect("write");
        let out = dir.join("trace.json");
        let skipped = merge(
            &[one, dir.join("missing.json")],
            &[(3, "agent 2".to_owned())],
            &out,
        )
        .expect("merge");
        assert_eq!(skipped.len(), 1);
        let doc: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&out).expect("read")).expect("json");
        let events = doc["traceEvents"].as_array().expect("array");
        let x: Vec<_> = events.iter().filter(|e| e["ph"] == "X").collect();
        assert_eq!(x.len(), 1);
        assert_eq!(x[0]["name"], "perceive");
        assert_eq!(x[0]["tid"], 3);
        assert_eq!(x[0]["args"]["round"], 7);
        let (ts, dur) = (
            x[0]["ts"].as_f64().expect("ts"),
            x[0]["dur"].as_f64().expect("dur"),
        );
        assert!(
            dur >= 1000.0,
            "the span was open for at least 1 ms, dur = {dur} µs"
        );
        assert!(
            // 1 µs: the f64 microseconds since the epoch have a resolution of 0.25 µs.
            before <= ts && ts + dur <= after + 1.0,
            "[{ts}, {}] µs lies outside the span's [{before}, {after}]",
            ts + dur
        );
        assert!(events.iter().any(|e| e["args"]["name"] == "agent 2"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
