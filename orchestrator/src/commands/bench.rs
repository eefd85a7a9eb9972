//! `swarm bench`.

use super::CommandResult;

/// Arguments of `swarm bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {}

/// Runs `swarm bench`.
pub fn run(_args: &BenchArgs) -> CommandResult {
    super::not_built("bench")
}
