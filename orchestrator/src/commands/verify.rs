//! `swarm verify`.

use super::CommandResult;

/// Arguments of `swarm verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {}

/// Runs `swarm verify`.
pub fn run(_args: &VerifyArgs) -> CommandResult {
    super::not_built("verify")
}
