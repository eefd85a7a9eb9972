//! Reading one key of the raw form into a checked value. Every error names the origin (file),
//! the dotted key, the value as written and what was expected.

use super::ScenarioError;
use super::raw::{Num, RawPoint};
use controller::{Cell, LogPolarQuantizer, Polar};
use serde::Serialize;
use serde::de::{DeserializeOwned, IntoDeserializer};
use std::fmt;

/// The checks of one scenario text; `origin` names it in errors.
pub(super) struct Keys<'a> {
    pub(super) origin: &'a str,
}

impl Keys<'_> {
    pub(super) fn err(&self, key: &str, value: impl fmt::Display, expected: &str) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }

    /// A finite number accepted by `ok`, or `default` when absent.
    pub(super) fn num(
        &self,
        key: &str,
        v: Option<Num>,
        default: f64,
        ok: impl Fn(f64) -> bool,
        expected: &str,
    ) -> Result<f64, ScenarioError> {
        let x = v.map(|n| n.0).unwrap_or(default);
        if x.is_finite() && ok(x) {
            Ok(x)
        } else {
            Err(self.err(key, x, expected))
        }
    }

    /// An integer in `range`, or `default` when absent.
    pub(super) fn int(
        &self,
        key: &str,
        v: Option<i64>,
        default: i64,
        range: std::ops::RangeInclusive<i64>,
    ) -> Result<i64, ScenarioError> {
        let x = v.unwrap_or(default);
        if range.contains(&x) {
            Ok(x)
        } else {
            let expected = if *range.end() == i64::MAX {
                format!("an integer >= {}", range.start())
            } else {
                format!("an integer in {}..={}", range.start(), range.end())
            };
            Err(self.err(key, x, &expected))
        }
    }

    /// The option whose `name` is `v`, or `default` when absent.
    pub(super) fn choice<T: Copy>(
        &self,
        key: &str,
        v: Option<&str>,
        default: T,
        options: &[T],
        name: impl Fn(T) -> &'static str,
    ) -> Result<T, ScenarioError> {
        let Some(v) = v else { return Ok(default) };
        options
            .iter()
            .copied()
            .find(|o| name(*o) == v)
            .ok_or_else(|| self.unknown(key, v, options.iter().map(|o| name(*o).to_string())))
    }

    /// `v` read by the type's own serde spelling (the one it is written with elsewhere, e.g. in
    /// the agents' configuration), or `default` when absent; `options` lists the accepted
    /// values in the error.
    pub(super) fn named<T: Serialize + DeserializeOwned>(
        &self,
        key: &str,
        v: Option<&str>,
        default: T,
        options: &[T],
    ) -> Result<T, ScenarioError> {
        let Some(v) = v else { return Ok(default) };
        let de: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
            v.into_deserializer();
        T::deserialize(de).map_err(|_| self.unknown(key, v, options.iter().map(serde_name)))
    }

    /// `v` is none of `accepted`.
    pub(super) fn unknown(
        &self,
        key: &str,
        v: &str,
        accepted: impl Iterator<Item = String>,
    ) -> ScenarioError {
        let names: Vec<String> = accepted.map(|n| format!("\"{n}\"")).collect();
        self.err(
            key,
            format!("\"{v}\""),
            &format!("one of {}", names.join(", ")),
        )
    }

    /// A point `{r, theta_deg}` or `{k, s}`; returns the polar value given and the cell.
    pub(super) fn point(
        &self,
        key: &str,
        p: &RawPoint,
        q: &LogPolarQuantizer,
    ) -> Result<(Polar, Cell), ScenarioError> {
        match (p.r, p.theta_deg, p.k, p.s) {
            (Some(r), Some(t), None, None) => {
                let r = self.num(
                    &format!("{key}.r"),
                    Some(r),
                    0.0,
                    |x| x > 0.0,
                    "a number > 0 (metres)",
                )?;
                let t = self.num(
                    &format!("{key}.theta_deg"),
                    Some(t),
                    0.0,
                    |_| true,
                    "a finite number (degrees)",
                )?;
                let given = Polar::new(r, t.to_radians());
                let cell = q
                    .cell(given)
                    .map_err(|e| self.err(&format!("{key}.r"), r, &e.to_string()))?;
                Ok((given, cell))
            }
            (None, None, Some(k), Some(s)) => {
                let k = self.int(
                    &format!("{key}.k"),
                    Some(k),
                    0,
                    i64::from(i32::MIN)..=i64::from(i32::MAX),
                )? as i32;
                let s = self.int(
                    &format!("{key}.s"),
                    Some(s),
                    0,
                    0..=i64::from(q.sectors()) - 1,
                )? as u32;
                let cell = Cell::new(k, s);
                Ok((q.value(cell), cell))
            }
            _ => Err(self.err(
                key,
                format!("{{{}}}", p.present_keys().join(", ")),
                "either { r, theta_deg } (metres, degrees) or { k, s } (cell indices)",
            )),
        }
    }
}

/// The serde spelling of a unit variant (`"log-polar"`).
fn serde_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => String::new(),
    }
}
