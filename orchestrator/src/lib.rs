//! The `swarm` CLI: one module per subcommand ([`commands`]). The work is done by the crates
//! beside it: `swarm-scenario` (the files), `swarm-runtime` (launch and host), `swarm-studies`
//! (calibrate and bench) and `swarm-viewer` (view and replay).

pub mod commands;
