//! `swarm calibrate`.

use super::CommandResult;

/// Arguments of `swarm calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {}

/// Runs `swarm calibrate`.
pub fn run(_args: &CalibrateArgs) -> CommandResult {
    super::not_built("calibrate")
}
