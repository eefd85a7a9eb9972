//! `swarm view`.

use super::CommandResult;

/// Arguments of `swarm view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {}

/// Runs `swarm view`.
pub fn run(_args: &ViewArgs) -> CommandResult {
    super::not_built("view")
}
