//! `swarm replay`.

use super::CommandResult;

/// Arguments of `swarm replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {}

/// Runs `swarm replay`.
pub fn run(_args: &ReplayArgs) -> CommandResult {
    super::not_built("replay")
}
