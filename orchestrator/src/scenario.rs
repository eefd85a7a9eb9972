//! Scenario files (TOML): the raw serde form and the validated form every command uses.
