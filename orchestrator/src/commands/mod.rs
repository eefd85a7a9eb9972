//! One module per `swarm` subcommand. Each defines its `clap` arguments and a `run` function.

use std::process::ExitCode;

/// The result of a subcommand: an exit code, or an error printed by `main` (exit code 2).
pub type CommandResult = anyhow::Result<ExitCode>;

/// `swarm bench`.
pub mod bench;
/// `swarm bench --wind`: the guarantees under wind.
pub mod bench_wind;
/// `swarm calibrate`.
pub mod calibrate;
/// `swarm check`.
pub mod check;
/// What the subcommands share on their command lines.
pub mod cli;
/// `swarm export`.
pub mod export;
/// `swarm host`.
pub mod host;
/// `swarm launch`.
pub mod launch;
/// `swarm perceive`.
pub mod perceive;
/// `swarm plot`.
pub mod plot;
/// `swarm render`.
pub mod render;
/// `swarm replay`.
pub mod replay;
/// `swarm simulate`.
pub mod simulate;
/// `swarm verify`.
pub mod verify;
/// `swarm view`.
pub mod view;
