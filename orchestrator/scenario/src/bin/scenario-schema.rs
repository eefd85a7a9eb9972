//! Writes the JSON Schemas of the scenario and hosts files into `docs/schema/` (or the folder
//! given): `cargo run -p swarm-scenario --bin scenario-schema`. A test fails while the files
//! in the repository differ from what this writes.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let dir = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/schema"),
        PathBuf::from,
    );
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("scenario-schema: {}: {e}", dir.display());
        return ExitCode::FAILURE;
    }
    for (name, text) in swarm_scenario::schema_files() {
        let path = dir.join(name);
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("scenario-schema: {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
        println!("wrote {}", path.display());
    }
    ExitCode::SUCCESS
}
