//! The orchestrator behind the `swarm` CLI: scenario files, the commands (check, verify,
//! simulate, render, perceive, launch, calibrate, bench, view), supervision of agent
//! processes, recording and figures.

pub mod bench;
pub mod calibrate;
pub mod commands;
pub mod host;
pub mod launch;
pub mod plot;
pub mod scenario;
pub mod viewer;
