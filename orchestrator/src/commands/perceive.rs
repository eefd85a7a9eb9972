//! `swarm perceive`.

use super::CommandResult;

/// Arguments of `swarm perceive`.
#[derive(Debug, clap::Args)]
pub struct PerceiveArgs {}

/// Runs `swarm perceive`.
pub fn run(_args: &PerceiveArgs) -> CommandResult {
    super::not_built("perceive")
}
