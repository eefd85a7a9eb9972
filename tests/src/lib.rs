//! Helpers for the end-to-end tests: locate the real binaries built by cargo, give every test
//! its own temp dir and IPC names.

use std::path::PathBuf;

/// Path of a binary of this workspace (`swarm`, `agent`, ...) in the cargo target directory
/// this test binary was built into.
///
/// The README's test command builds the binaries first (`cargo build --workspace --bins`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile> directory");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "binary {} not found: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// A run id unique to this test process and tag, safe to use as an IPC name.
pub fn unique_run_id(tag: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("t{}{}{}", tag, std::process::id(), n)
}
