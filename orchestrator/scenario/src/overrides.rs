//! Scenario overrides from the command line: `--set section.key=value` (repeatable), applied
//! to the file's TOML before it is validated, so a swept key is checked like a key in the file.

use crate::ScenarioError;

/// One `--set KEY=VALUE`: a dotted key (`run.schedule`, `seed`) and a TOML value. A value that
/// is not TOML (`--set perception.model=vision`) is taken as a string.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// As given, `section.key=value`.
    pub text: String,
    /// The key's path, e.g. `["run", "schedule"]`.
    pub path: Vec<String>,
    /// The value.
    pub value: toml::Value,
}

impl Override {
    /// Parses `section.key=value`.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let bad = |reason: &str| ScenarioError::Override {
            arg: text.to_owned(),
            reason: reason.to_owned(),
        };
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| bad("expected KEY=VALUE, e.g. swarm.followers=12"))?;
        let path: Vec<String> = key.trim().split('.').map(|s| s.trim().to_owned()).collect();
        if path.iter().any(String::is_empty) || path.len() > 2 {
            return Err(bad(
                "expected a key `section.key` (or `name`, `seed`), e.g. run.schedule",
            ));
        }
        let value = value.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or(toml::Value::String(value.to_owned())),
            Err(_) => toml::Value::String(value.to_owned()),
        };
        Ok(Self {
            text: text.to_owned(),
            path,
            value,
        })
    }
}

/// The keys the scenario file has: each section with its keys (from the schema), and the
/// top-level keys with an empty list.
fn known_keys() -> Vec<(String, Vec<String>)> {
    let schema = crate::scenario_schema();
    let defs = &schema["$defs"];
    let mut out = Vec::new();
    if let Some(props) = schema["properties"].as_object() {
        for (name, p) in props {
            let r = p["$ref"].as_str().or_else(|| {
                p["anyOf"]
                    .as_array()
                    .and_then(|a| a.iter().find_map(|x| x["$ref"].as_str()))
            });
            let keys = r
                .and_then(|r| r.rsplit('/').next())
                .and_then(|d| defs[d]["properties"].as_object())
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default();
            out.push((name.clone(), keys));
        }
    }
    out
}

/// `text` (a scenario file) with `overrides` applied, as TOML text. A key that the scenario
/// file does not have is an error naming it and the keys that exist.
pub fn apply(text: &str, origin: &str, overrides: &[Override]) -> Result<String, ScenarioError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        origin: origin.to_owned(),
        line: e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1),
        key: None,
        message: e.message().trim().to_owned(),
    })?;
    let known = known_keys();
    for o in overrides {
        let bad = |reason: String| ScenarioError::Override {
            arg: o.text.clone(),
            reason,
        };
        let top: Vec<&str> = known
            .iter()
            .filter(|(_, k)| k.is_empty())
            .map(|(n, _)| n.as_str())
            .collect();
        match o.path.as_slice() {
            [key] => {
                if !top.contains(&key.as_str()) {
                    return Err(bad(format!(
                        "`{key}` is not a top-level key of a scenario (those are {}; a section's \
                         key is written `section.key`)",
                        top.join(", ")
                    )));
                }
                table.insert(key.clone(), o.value.clone());
            }
            [section, key] => {
                let Some((_, keys)) = known.iter().find(|(n, k)| n == section && !k.is_empty())
                else {
                    let sections: Vec<&str> = known
                        .iter()
                        .filter(|(_, k)| !k.is_empty())
                        .map(|(n, _)| n.as_str())
                        .collect();
                    return Err(bad(format!(
                        "`[{section}]` is not a section of a scenario (those are {})",
                        sections.join(", ")
                    )));
                };
                if !keys.contains(key) {
                    return Err(bad(format!(
                        "`{key}` is not a key of `[{section}]` (those are {})",
                        keys.join(", ")
                    )));
                }
                let entry = table
                    .entry(section.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                match entry {
                    toml::Value::Table(t) => {
                        t.insert(key.clone(), o.value.clone());
                    }
                    _ => return Err(bad(format!("`{section}` in {origin} is not a table"))),
                }
            }
            _ => return Err(bad("expected `section.key` or a top-level key".to_owned())),
        }
    }
    toml::to_string(&table).map_err(|e| ScenarioError::Override {
        arg: overrides
            .iter()
            .map(|o| o.text.as_str())
            .collect::<Vec<_>>()
            .join(" "),
        reason: format!("the overridden scenario cannot be written as TOML: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_toml_or_else_a_string() {
        let o = Override::parse("swarm.followers=12").expect("parse");
        assert_eq!(o.path, ["swarm", "followers"]);
        assert_eq!(o.value, toml::Value::Integer(12));
        let o = Override::parse("perception.model=vision").expect("parse");
        assert_eq!(o.value, toml::Value::String("vision".into()));
        let o = Override::parse("quantizer.omega=0.55").expect("parse");
        assert_eq!(o.value, toml::Value::Float(0.55));
        assert!(Override::parse("swarm.followers").is_err());
        assert!(Override::parse("a.b.c=1").is_err());
    }

    #[test]
    fn an_unknown_key_or_section_is_an_error_naming_it_and_the_known_ones() {
        let text = "[swarm]\nfollowers = 4\n";
        let e = apply(
            text,
            "x.toml",
            &[Override::parse("swarm.follower=3").expect("p")],
        )
        .expect_err("unknown key");
        let m = e.to_string();
        assert!(
            m.contains("swarm.follower=3") && m.contains("followers"),
            "{m}"
        );
        let e = apply(
            text,
            "x.toml",
            &[Override::parse("vehicle.mass=3").expect("p")],
        )
        .expect_err("unknown section");
        assert!(e.to_string().contains("[vehicle]"), "{e}");
    }

    #[test]
    fn an_override_replaces_the_files_value_and_adds_missing_sections() {
        let text = "seed = 1\n[swarm]\nfollowers = 4\n";
        let out = apply(
            text,
            "x.toml",
            &[
                Override::parse("swarm.followers=6").expect("p"),
                Override::parse("run.schedule=parallel").expect("p"),
                Override::parse("seed=9").expect("p"),
            ],
        )
        .expect("apply");
        let t: toml::Table = toml::from_str(&out).expect("toml");
        assert_eq!(t["swarm"]["followers"].as_integer(), Some(6));
        assert_eq!(t["run"]["schedule"].as_str(), Some("parallel"));
        assert_eq!(t["seed"].as_integer(), Some(9));
    }
}
