//! `swarm render`.

use super::CommandResult;

/// Arguments of `swarm render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {}

/// Runs `swarm render`.
pub fn run(_args: &RenderArgs) -> CommandResult {
    super::not_built("render")
}
