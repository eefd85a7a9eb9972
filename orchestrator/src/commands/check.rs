//! `swarm check`.

use super::CommandResult;

/// Arguments of `swarm check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {}

/// Runs `swarm check`.
pub fn run(_args: &CheckArgs) -> CommandResult {
    super::not_built("check")
}
