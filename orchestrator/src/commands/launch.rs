//! `swarm launch`.

use super::CommandResult;

/// Arguments of `swarm launch`.
#[derive(Debug, clap::Args)]
pub struct LaunchArgs {}

/// Runs `swarm launch`.
pub fn run(_args: &LaunchArgs) -> CommandResult {
    super::not_built("launch")
}
