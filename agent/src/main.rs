//! The `agent` binary: one drone process. Started by the orchestrator.
fn main() -> std::process::ExitCode {
    eprintln!("agent: not built yet (see the runtime issue)");
    std::process::ExitCode::from(2)
}
