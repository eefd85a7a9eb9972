//! `swarm simulate`.

use super::CommandResult;

/// Arguments of `swarm simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {}

/// Runs `swarm simulate`.
pub fn run(_args: &SimulateArgs) -> CommandResult {
    super::not_built("simulate")
}
