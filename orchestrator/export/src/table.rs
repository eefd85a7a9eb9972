//! The run as one flat table: one row per round per mover, typed columns, no nesting, so
//! that pandas and polars read it without reshaping. [`COLUMNS`] documents every column;
//! [`rows`] builds them, `write_csv` and [`crate::parquet::write_parquet`] write them.

use crate::ExportError;
use crate::run::Run;
use serde::Serialize;
use std::path::Path;

/// A column's type in the Parquet file (and what pandas reads from the CSV).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    /// Unsigned 64-bit integer, never null.
    U64,
    /// Unsigned 32-bit integer, never null.
    U32,
    /// Signed 32-bit integer; null where the value is absent.
    I32,
    /// 64-bit float; null where the value is absent.
    F64,
    /// Boolean; null where the value is absent.
    Bool,
    /// UTF-8 string; null where the value is absent.
    Str,
}

/// One column: name, type, whether it may be null, and what it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// The column's name (the CSV header and the Parquet field).
    pub name: &'static str,
    /// Its type.
    pub ty: ColumnType,
    /// Whether it may be null (empty in the CSV).
    pub nullable: bool,
    /// What it holds.
    pub doc: &'static str,
}

const fn col(name: &'static str, ty: ColumnType, nullable: bool, doc: &'static str) -> Column {
    Column {
        name,
        ty,
        nullable,
        doc,
    }
}

use ColumnType::{Bool, F64, I32, Str, U32, U64};

/// Every column, in order (the guide's table is this list).
pub const COLUMNS: &[Column] = &[
    col(
        "round",
        U64,
        false,
        "the round from 1 (an async update: its line, from 1)",
    ),
    col(
        "sim_time_s",
        F64,
        false,
        "simulated seconds at the round's end",
    ),
    col(
        "start_s",
        F64,
        false,
        "simulated seconds at the round's start",
    ),
    col(
        "wall_time_s",
        F64,
        true,
        "wall-clock seconds from the start of round 1 to the end of this one",
    ),
    col(
        "pair_i",
        U32,
        false,
        "the mover's gossip pair (i, i+1): i (under parallel, its own pair of the round)",
    ),
    col("pair_j", U32, false, "the mover's gossip pair: i+1"),
    col("agent", U32, false, "the mover (1..=N)"),
    col(
        "skipped",
        Bool,
        false,
        "the pair did not move (a perception failure)",
    ),
    col(
        "perceived_x",
        F64,
        true,
        "estimate ŷ, metres (null: no estimate)",
    ),
    col("perceived_y", F64, true, "estimate ŷ, metres"),
    col("perceived_k", I32, true, "Q(ŷ): radial index k"),
    col("perceived_s", I32, true, "Q(ŷ): angular index s"),
    col(
        "true_x",
        F64,
        false,
        "true relative position y before the move, metres",
    ),
    col(
        "true_y",
        F64,
        false,
        "true relative position y before the move, metres",
    ),
    col("true_k", I32, true, "Q(y): radial index"),
    col("true_s", I32, true, "Q(y): angular index"),
    col("contract_ok", Bool, true, "Q(ŷ) = Q(y) (null: no estimate)"),
    col(
        "new_k",
        I32,
        false,
        "the controller's new cell: radial index",
    ),
    col(
        "new_s",
        I32,
        false,
        "the controller's new cell: angular index",
    ),
    col(
        "displacement_x",
        F64,
        false,
        "commanded displacement, metres",
    ),
    col(
        "displacement_y",
        F64,
        false,
        "commanded displacement, metres",
    ),
    col(
        "true_after_x",
        F64,
        false,
        "true relative position y after the move, metres",
    ),
    col(
        "true_after_y",
        F64,
        false,
        "true relative position y after the move, metres",
    ),
    col(
        "position_x",
        F64,
        false,
        "the mover's absolute true position after the round (leader at the origin), metres",
    ),
    col(
        "position_y",
        F64,
        false,
        "the mover's absolute true position after the round, metres",
    ),
    col(
        "miss",
        Str,
        true,
        "why there was no estimate (dropout, failed, move-refused, ...)",
    ),
    col(
        "min_consecutive_m",
        F64,
        false,
        "smallest |y_i| over the round's motion, any i",
    ),
    col(
        "max_consecutive_m",
        F64,
        false,
        "largest |y_i| over the round's motion",
    ),
    col(
        "min_any_m",
        F64,
        false,
        "smallest distance of any two drones over the motion",
    ),
    col(
        "contract_violations",
        U32,
        false,
        "estimates of the round with Q(ŷ) ≠ Q(y)",
    ),
    col(
        "safe",
        Bool,
        false,
        "the round stayed in the safe set throughout its motion",
    ),
    col(
        "converged",
        Bool,
        false,
        "the run had converged after this round",
    ),
];

/// One row: one mover of one round. Field order is [`COLUMNS`]'s.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(missing_docs)] // Each field is documented in COLUMNS, under its name.
pub struct Row {
    pub round: u64,
    pub sim_time_s: f64,
    pub start_s: f64,
    pub wall_time_s: Option<f64>,
    pub pair_i: u32,
    pub pair_j: u32,
    pub agent: u32,
    pub skipped: bool,
    pub perceived_x: Option<f64>,
    pub perceived_y: Option<f64>,
    pub perceived_k: Option<i32>,
    pub perceived_s: Option<i32>,
    pub true_x: f64,
    pub true_y: f64,
    pub true_k: Option<i32>,
    pub true_s: Option<i32>,
    pub contract_ok: Option<bool>,
    pub new_k: i32,
    pub new_s: i32,
    pub displacement_x: f64,
    pub displacement_y: f64,
    pub true_after_x: f64,
    pub true_after_y: f64,
    pub position_x: f64,
    pub position_y: f64,
    pub miss: Option<String>,
    pub min_consecutive_m: f64,
    pub max_consecutive_m: f64,
    pub min_any_m: f64,
    pub contract_violations: u32,
    pub safe: bool,
    pub converged: bool,
}

/// `s` of a cell as a signed column (`s < M`, far below `i32::MAX`).
fn s_index(s: u32) -> i32 {
    i32::try_from(s).unwrap_or(i32::MAX)
}

/// Every row of the run: its rounds in order, each round's movers in the record's order.
pub fn rows(run: &Run) -> Vec<Row> {
    let mut out = Vec::new();
    for step in &run.steps {
        let r = &step.line.record;
        for m in &r.movers {
            // Under `parallel` the mover's own pair of the round (pairs are three or more apart,
            // so one holds it); else the round's pair.
            let pair = r
                .pairs
                .iter()
                .copied()
                .find(|p| p.contains(&m.agent))
                .unwrap_or(r.pair);
            let p = step
                .positions
                .get(m.agent as usize)
                .copied()
                .unwrap_or([f64::NAN; 2]);
            out.push(Row {
                round: r.round,
                sim_time_s: r.sim_time_s,
                start_s: step.start_s,
                wall_time_s: step.line.wall_time_s,
                pair_i: pair[0],
                pair_j: pair[1],
                agent: m.agent,
                skipped: r.skipped,
                perceived_x: m.perceived.map(|p| p[0]),
                perceived_y: m.perceived.map(|p| p[1]),
                perceived_k: m.perceived_cell.map(|c| c.k),
                perceived_s: m.perceived_cell.map(|c| s_index(c.s)),
                true_x: m.true_before[0],
                true_y: m.true_before[1],
                true_k: m.true_cell.map(|c| c.k),
                true_s: m.true_cell.map(|c| s_index(c.s)),
                contract_ok: m.contract_ok,
                new_k: m.new_cell.k,
                new_s: s_index(m.new_cell.s),
                displacement_x: m.displacement[0],
                displacement_y: m.displacement[1],
                true_after_x: m.true_after[0],
                true_after_y: m.true_after[1],
                position_x: p[0],
                position_y: p[1],
                miss: m.miss.clone(),
                min_consecutive_m: r.clearance.min_consecutive,
                max_consecutive_m: r.clearance.max_consecutive,
                min_any_m: r.clearance.min_any,
                contract_violations: r.contract_violations,
                safe: r.safe,
                converged: r.converged,
            });
        }
    }
    out
}

/// Writes `rows` as CSV with a header line ([`COLUMNS`]' names); a null is an empty field.
pub fn write_csv(rows: &[Row], out: &Path) -> Result<(), ExportError> {
    let err = |source: csv::Error| ExportError::Csv {
        path: out.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(out).map_err(err)?;
    for row in rows {
        w.serialize(row).map_err(err)?;
    }
    if rows.is_empty() {
        w.write_record(COLUMNS.iter().map(|c| c.name))
            .map_err(err)?;
    }
    w.flush().map_err(|source| ExportError::Write {
        path: out.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_has_exactly_the_documented_columns_in_order() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("t.csv");
        let row = Row {
            round: 1,
            sim_time_s: 0.5,
            start_s: 0.0,
            wall_time_s: None,
            pair_i: 1,
            pair_j: 2,
            agent: 1,
            skipped: false,
            perceived_x: None,
            perceived_y: None,
            perceived_k: None,
            perceived_s: None,
            true_x: 1.0,
            true_y: 2.0,
            true_k: Some(3),
            true_s: Some(4),
            contract_ok: None,
            new_k: 3,
            new_s: 4,
            displacement_x: 0.0,
            displacement_y: 0.0,
            true_after_x: 1.0,
            true_after_y: 2.0,
            position_x: 1.0,
            position_y: 2.0,
            miss: Some("dropout".into()),
            min_consecutive_m: 1.0,
            max_consecutive_m: 2.0,
            min_any_m: 1.0,
            contract_violations: 0,
            safe: true,
            converged: false,
        };
        write_csv(&[row], &path).expect("csv");
        let text = std::fs::read_to_string(&path).expect("read");
        let header: Vec<&str> = text.lines().next().expect("header").split(',').collect();
        let names: Vec<&str> = COLUMNS.iter().map(|c| c.name).collect();
        assert_eq!(header, names);
        let fields: Vec<&str> = text.lines().nth(1).expect("row").split(',').collect();
        assert_eq!(fields.len(), names.len());
        assert_eq!(fields[3], "", "a null wall time is an empty field");
        assert_eq!(fields[25], "dropout");
    }
}
