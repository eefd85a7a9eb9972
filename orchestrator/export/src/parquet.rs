//! The flat table ([`crate::table`]) as a Parquet file, written column by column with the
//! `parquet` crate's own writer (no Arrow): every column typed as [`COLUMNS`] says (unsigned
//! integers with their logical type, strings as UTF-8), optional ones with definition levels,
//! zstd-compressed pages, one row group per 65,536 rows.

use crate::ExportError;
use crate::table::{COLUMNS, ColumnType, Row};
use parquet::basic::{Compression, ZstdLevel};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::{SerializedColumnWriter, SerializedFileWriter};
use parquet::schema::parser::parse_message_type;
use serde_json::Value;
use std::path::Path;
use std::sync::Arc;

/// Rows per row group.
const GROUP_ROWS: usize = 65_536;

/// The Parquet schema of [`COLUMNS`], in the text form `parse_message_type` reads.
pub fn schema_text() -> String {
    let mut s = String::from("message swarm_rounds {\n");
    for c in COLUMNS {
        let (physical, logical) = match c.ty {
            ColumnType::U64 => ("int64", " (INTEGER(64,false))"),
            ColumnType::U32 => ("int32", " (INTEGER(32,false))"),
            ColumnType::I32 => ("int32", ""),
            ColumnType::F64 => ("double", ""),
            ColumnType::Bool => ("boolean", ""),
            ColumnType::Str => ("binary", " (STRING)"),
        };
        let rep = if c.nullable { "optional" } else { "required" };
        s.push_str(&format!("  {rep} {physical} {}{logical};\n", c.name));
    }
    s.push('}');
    s
}

/// One column of a row group: its values (the present ones) and definition levels.
fn write_column(
    col: &mut SerializedColumnWriter<'_>,
    ty: ColumnType,
    nullable: bool,
    cells: &[&Value],
) -> parquet::errors::Result<()> {
    let levels: Vec<i16> = cells.iter().map(|v| i16::from(!v.is_null())).collect();
    let def = nullable.then_some(levels.as_slice());
    let present = || cells.iter().filter(|v| !nullable || !v.is_null());
    match ty {
        // Unsigned values are stored in the signed physical type, bit for bit.
        ColumnType::U64 => {
            let v: Vec<i64> = present().map(|v| v.as_u64().unwrap_or(0) as i64).collect();
            col.typed::<Int64Type>().write_batch(&v, def, None)?;
        }
        ColumnType::U32 | ColumnType::I32 => {
            let v: Vec<i32> = present()
                .map(|v| v.as_i64().or(v.as_u64().map(|u| u as i64)).unwrap_or(0) as i32)
                .collect();
            col.typed::<Int32Type>().write_batch(&v, def, None)?;
        }
        // JSON has no NaN: a required float that serialised as null was not a number.
        ColumnType::F64 => {
            let v: Vec<f64> = present().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect();
            col.typed::<DoubleType>().write_batch(&v, def, None)?;
        }
        ColumnType::Bool => {
            let v: Vec<bool> = present().map(|v| v.as_bool().unwrap_or(false)).collect();
            col.typed::<BoolType>().write_batch(&v, def, None)?;
        }
        ColumnType::Str => {
            let v: Vec<ByteArray> = present()
                .map(|v| ByteArray::from(v.as_str().unwrap_or("")))
                .collect();
            col.typed::<ByteArrayType>().write_batch(&v, def, None)?;
        }
    }
    Ok(())
}

/// Writes `rows` to the Parquet file `out` (created or truncated).
pub fn write_parquet(rows: &[Row], out: &Path) -> Result<(), ExportError> {
    let err = |source| ExportError::Parquet {
        path: out.to_path_buf(),
        source,
    };
    let schema = Arc::new(parse_message_type(&schema_text()).map_err(err)?);
    let props = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .set_created_by(concat!("swarm-export ", env!("CARGO_PKG_VERSION")).to_owned())
            .build(),
    );
    let file = std::fs::File::create(out).map_err(|source| ExportError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let mut writer = SerializedFileWriter::new(file, schema, props).map_err(err)?;
    for group in rows.chunks(GROUP_ROWS) {
        // Each row as its JSON object: the columns by name, exactly as the CSV has them.
        let values: Vec<Value> = group
            .iter()
            .map(|r| serde_json::to_value(r).unwrap_or(Value::Null))
            .collect();
        let mut rg = writer.next_row_group().map_err(err)?;
        let mut i = 0;
        while let Some(mut col) = rg.next_column().map_err(err)? {
            let c = COLUMNS[i];
            let cells: Vec<&Value> = values.iter().map(|v| &v[c.name]).collect();
            write_column(&mut col, c.ty, c.nullable, &cells).map_err(err)?;
            col.close().map_err(err)?;
            i += 1;
        }
        rg.close().map_err(err)?;
    }
    writer.close().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schema_parses_and_names_every_column() {
        let schema = parse_message_type(&schema_text()).expect("schema");
        let fields = schema.get_fields();
        assert_eq!(fields.len(), COLUMNS.len());
        for (f, c) in fields.iter().zip(COLUMNS) {
            assert_eq!(f.name(), c.name);
            assert_eq!(f.is_optional(), c.nullable, "{}", c.name);
        }
    }
}
