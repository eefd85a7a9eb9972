//! The JSON Schemas under `docs/schema/` are the ones the types give, and they name every key the
//! example scenarios use.

use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_schemas_in_docs_are_current() {
    for (name, text) in swarm_scenario::schema_files() {
        let path = repo().join("docs/schema").join(name);
        let on_disk =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            on_disk == text,
            "{} is stale: run `cargo run -p swarm-scenario --bin scenario-schema`",
            path.display()
        );
    }
}

/// The schema object of `key` under `schema` (following `$ref`s and `anyOf` of `Option`s).
fn property<'a>(
    root: &'a serde_json::Value,
    schema: &'a serde_json::Value,
    key: &str,
) -> Option<&'a serde_json::Value> {
    let resolve = |v: &'a serde_json::Value| -> &'a serde_json::Value {
        let mut v = v;
        loop {
            if let Some(r) = v.get("$ref").and_then(|r| r.as_str()) {
                let name = r.rsplit('/').next().unwrap_or("");
                v = &root["$defs"][name];
            } else if let Some(any) = v.get("anyOf").and_then(|a| a.as_array()) {
                match any.iter().find(|x| x.get("type") != Some(&"null".into())) {
                    Some(x) => v = x,
                    None => return v,
                }
            } else {
                return v;
            }
        }
    };
    resolve(schema).get("properties")?.get(key).map(resolve)
}

#[test]
fn the_scenario_schema_names_every_key_of_every_example_and_refuses_others() {
    let schema = swarm_scenario::scenario_schema();
    assert_eq!(schema["additionalProperties"], false);
    let mut checked = 0;
    for entry in std::fs::read_dir(repo().join("examples")).expect("examples/") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).expect("read");
        let file: toml::Table = toml::from_str(&text).expect("toml");
        for (key, value) in &file {
            let section = property(&schema, &schema, key)
                .unwrap_or_else(|| panic!("{}: `{key}` is not in the schema", path.display()));
            if let toml::Value::Table(t) = value {
                assert_eq!(section["additionalProperties"], false, "[{key}]");
                for k in t.keys() {
                    assert!(
                        property(&schema, section, k).is_some(),
                        "{}: `{key}.{k}` is not in the schema",
                        path.display()
                    );
                    checked += 1;
                }
            }
        }
        // The parser accepts the file the schema describes.
        swarm_scenario::Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    assert!(checked > 40, "only {checked} keys checked");
    // A key the parser refuses is not in the schema either.
    assert!(property(&schema, &schema["properties"]["swarm"], "follower").is_none());
    assert!(swarm_scenario::Scenario::from_toml_str("[swarm]\nfollower = 3\n", "x.toml").is_err());
}

#[test]
fn the_hosts_schema_describes_the_hosts_file() {
    let schema = swarm_scenario::hosts::hosts_schema();
    assert_eq!(schema["additionalProperties"], false);
    for key in ["auth", "zenoh", "tls", "hosts"] {
        assert!(property(&schema, &schema, key).is_some(), "{key}");
    }
    let hosts = property(&schema, &schema, "hosts").expect("hosts");
    let host = &hosts["items"];
    for key in ["name", "endpoint", "agents"] {
        assert!(property(&schema, host, key).is_some(), "hosts[].{key}");
    }
}

#[test]
fn a_scenario_serializes_as_its_file_is_written() {
    let s = swarm_scenario::Scenario::default_embedded().expect("default");
    let v = serde_json::to_value(&s).expect("serialize");
    let schema = swarm_scenario::scenario_schema();
    // Every section of the file is a section of the serialized scenario, with the file's keys.
    for (section, keys) in [
        (
            "swarm",
            &["followers", "altitude_m", "speed_mps", "attitude_sigma_deg"][..],
        ),
        (
            "quantizer",
            &["step_radius", "sectors", "omega", "angle_update"][..],
        ),
        ("safety", &["d_min", "d_max", "geofence_m"][..]),
        (
            "perception",
            &["model", "dropout", "sigma_r0", "delay_ms"][..],
        ),
        ("environment", &["kind", "fog"][..]),
        ("motion", &["path"][..]),
        (
            "run",
            &[
                "max_rounds",
                "schedule",
                "tick_hz",
                "max_skew_ms",
                "on_unsafe",
            ][..],
        ),
    ] {
        let sec = property(&schema, &schema, section).expect("section in schema");
        for k in keys {
            assert!(
                v[section].get(*k).is_some(),
                "{section}.{k} not serialized: {v}"
            );
            assert!(
                property(&schema, sec, k).is_some(),
                "{section}.{k} not in schema"
            );
        }
    }
    assert_eq!(v["swarm"]["followers"], 8);
    assert_eq!(v["perception"]["model"], "contract");
    assert_eq!(v["quantizer"]["angle_update"], "shortest-arc");
    assert_eq!(v["run"]["schedule"], "sequential");
    assert_eq!(v["seed"], s.seed);
}
