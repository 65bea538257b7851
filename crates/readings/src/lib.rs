//! # trical-readings
//!
//! The `readings.csv` interchange format (architecture.md): one row per averaged stop,
//!
//! ```text
//! mounting,pass,position,phi_set_deg,phi_read_deg,ux_v,uy_v,uz_v,ux_std_v,uy_std_v,uz_std_v,n_samples,temperature_c,time_utc,settle_s,ux_residual_v,uy_residual_v,uz_residual_v,settled
//! ```
//!
//! The last five say how the stop settled when the daemon judged it from the readings
//! (`trical_solver::settling`): seconds from the end of the move, each channel's fitted
//! transient left when averaging began, and `true`/`false` (`false`: the settling limit passed
//! first). They are empty for a fixed settle time; files from before they existed (the first
//! 14 columns, [`LEGACY_COLUMNS`]) still read.
//!
//! [`parse`] reads it with errors that name the line and the column; columns may come in any
//! order, optional columns (`phi_read_deg`, the stds, `n_samples`, `temperature_c`, `time_utc`,
//! the settling columns) may be absent or empty, lines starting with `#` are comments. [`write`] writes the columns
//! in the order above with shortest round-trip number formatting, so `parse(write(x)) == x`.
//! The daemon's journal and `trical solve` both use this crate.

pub mod examples;

use std::io::{Read, Write};

use trical_solver::{Mounting, Reading, StopSettling};

/// The columns in the order [`write`] uses.
pub const COLUMNS: [&str; 19] = [
    "mounting",
    "pass",
    "position",
    "phi_set_deg",
    "phi_read_deg",
    "ux_v",
    "uy_v",
    "uz_v",
    "ux_std_v",
    "uy_std_v",
    "uz_std_v",
    "n_samples",
    "temperature_c",
    "time_utc",
    "settle_s",
    "ux_residual_v",
    "uy_residual_v",
    "uz_residual_v",
    "settled",
];

/// How many of [`COLUMNS`] files written before the settling columns have.
pub const LEGACY_COLUMNS: usize = 14;

/// The settling columns, all filled or all empty in a row.
const SETTLING_COLUMNS: [&str; 5] = [
    "settle_s",
    "ux_residual_v",
    "uy_residual_v",
    "uz_residual_v",
    "settled",
];

/// Columns every file must have.
pub const REQUIRED_COLUMNS: [&str; 7] = [
    "mounting",
    "pass",
    "position",
    "phi_set_deg",
    "ux_v",
    "uy_v",
    "uz_v",
];

/// What is wrong with a readings file.
#[derive(Debug, thiserror::Error)]
pub enum ReadingsError {
    /// The file could not be read.
    #[error("cannot read the readings: {0}")]
    Io(#[from] std::io::Error),
    /// The file has no header line.
    #[error("the readings file is empty: expected a header line ({})", COLUMNS.join(","))]
    NoHeader,
    /// The file has a header but no data rows.
    #[error("the readings file has a header but no data rows")]
    NoRows,
    /// A required column is not in the header.
    #[error("line {line}: missing column {column:?} (required: {})", REQUIRED_COLUMNS.join(", "))]
    MissingColumn {
        /// Line of the header.
        line: u64,
        /// The missing column.
        column: &'static str,
    },
    /// The header names a column the format does not have.
    #[error("line {line}: unknown column {column:?} (known: {})", COLUMNS.join(", "))]
    UnknownColumn {
        /// Line of the header.
        line: u64,
        /// The unknown name.
        column: String,
    },
    /// A column appears twice.
    #[error("line {line}: column {column:?} appears twice")]
    DuplicateColumn {
        /// Line of the header.
        line: u64,
        /// The repeated name.
        column: String,
    },
    /// A cell does not hold what its column needs.
    #[error("line {line}, column {column}: {value:?} is not {expected}")]
    BadCell {
        /// 1-based line in the file.
        line: u64,
        /// The column's name.
        column: &'static str,
        /// The cell's text.
        value: String,
        /// What the column needs.
        expected: &'static str,
    },
    /// A required cell is empty.
    #[error("line {line}, column {column}: empty, but the column is required")]
    EmptyCell {
        /// 1-based line.
        line: u64,
        /// The column.
        column: &'static str,
    },
    /// Some but not all of the three std columns are filled.
    #[error("line {line}: ux_std_v, uy_std_v and uz_std_v must be all filled or all empty")]
    PartialStd {
        /// 1-based line.
        line: u64,
    },
    /// Some but not all of the settling columns are filled.
    #[error("line {line}: settle_s, ux_residual_v, uy_residual_v, uz_residual_v and settled must be all filled or all empty")]
    PartialSettling {
        /// 1-based line.
        line: u64,
    },
    /// The CSV structure itself is broken (wrong number of fields, bad quoting).
    #[error("line {line}: {message}")]
    Malformed {
        /// 1-based line.
        line: u64,
        /// What the CSV reader found.
        message: String,
    },
}

/// A parsed file: the readings and the line each came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadingsFile {
    /// The rows, in file order.
    pub readings: Vec<Reading>,
    /// `lines[i]` is the 1-based line of `readings[i]`.
    pub lines: Vec<u64>,
}

/// Index of each known column in the file's header.
struct Header {
    index: [Option<usize>; COLUMNS.len()],
}

impl Header {
    fn parse(record: &csv::StringRecord, line: u64) -> Result<Self, ReadingsError> {
        let mut index = [None; COLUMNS.len()];
        for (position, name) in record.iter().enumerate() {
            let name = name.trim();
            let known = COLUMNS.iter().position(|c| *c == name).ok_or_else(|| {
                ReadingsError::UnknownColumn {
                    line,
                    column: name.to_string(),
                }
            })?;
            if index[known].replace(position).is_some() {
                return Err(ReadingsError::DuplicateColumn {
                    line,
                    column: name.to_string(),
                });
            }
        }
        for column in REQUIRED_COLUMNS {
            let known = COLUMNS.iter().position(|c| *c == column).expect("listed");
            if index[known].is_none() {
                return Err(ReadingsError::MissingColumn { line, column });
            }
        }
        Ok(Header { index })
    }
}

/// One data row being read, with its line for errors.
struct Row<'a> {
    record: &'a csv::StringRecord,
    header: &'a Header,
    line: u64,
}

impl Row<'_> {
    fn text(&self, column: &'static str) -> Option<&str> {
        let known = COLUMNS.iter().position(|c| *c == column).expect("listed");
        self.header.index[known]
            .and_then(|i| self.record.get(i))
            .map(str::trim)
            .filter(|s| !s.is_empty())
    }

    fn required(&self, column: &'static str) -> Result<&str, ReadingsError> {
        self.text(column).ok_or(ReadingsError::EmptyCell {
            line: self.line,
            column,
        })
    }

    fn number<T: std::str::FromStr>(
        &self,
        column: &'static str,
        text: &str,
        expected: &'static str,
    ) -> Result<T, ReadingsError> {
        text.parse().map_err(|_| ReadingsError::BadCell {
            line: self.line,
            column,
            value: text.to_string(),
            expected,
        })
    }

    fn required_f64(&self, column: &'static str) -> Result<f64, ReadingsError> {
        let text = self.required(column)?;
        self.number(column, text, "a number")
    }

    fn optional_f64(&self, column: &'static str) -> Result<Option<f64>, ReadingsError> {
        self.text(column)
            .map(|t| self.number(column, t, "a number"))
            .transpose()
    }

    fn reading(&self) -> Result<Reading, ReadingsError> {
        let mounting_text = self.required("mounting")?;
        let mounting: Mounting = mounting_text.parse().map_err(|_| ReadingsError::BadCell {
            line: self.line,
            column: "mounting",
            value: mounting_text.to_string(),
            expected: "a mounting (M1, M2 or M3)",
        })?;
        let pass = self.number("pass", self.required("pass")?, "a whole number >= 1")?;
        let position = self.number(
            "position",
            self.required("position")?,
            "a whole number >= 1",
        )?;
        let stds = [
            self.optional_f64("ux_std_v")?,
            self.optional_f64("uy_std_v")?,
            self.optional_f64("uz_std_v")?,
        ];
        let std_v = match stds {
            [Some(x), Some(y), Some(z)] => Some([x, y, z]),
            [None, None, None] => None,
            _ => return Err(ReadingsError::PartialStd { line: self.line }),
        };
        let n_samples = self
            .text("n_samples")
            .map(|t| self.number("n_samples", t, "a whole number"))
            .transpose()?
            .unwrap_or(1);
        Ok(Reading {
            mounting,
            pass,
            position,
            phi_set_deg: self.required_f64("phi_set_deg")?,
            phi_read_deg: self.optional_f64("phi_read_deg")?,
            u_v: [
                self.required_f64("ux_v")?,
                self.required_f64("uy_v")?,
                self.required_f64("uz_v")?,
            ],
            std_v,
            n_samples,
            temperature_c: self.optional_f64("temperature_c")?,
            time_utc: self.text("time_utc").map(str::to_string),
            settling: self.settling()?,
        })
    }

    fn settling(&self) -> Result<Option<StopSettling>, ReadingsError> {
        let filled = SETTLING_COLUMNS
            .iter()
            .filter(|c| self.text(c).is_some())
            .count();
        if filled == 0 {
            return Ok(None);
        }
        if filled < SETTLING_COLUMNS.len() {
            return Err(ReadingsError::PartialSettling { line: self.line });
        }
        Ok(Some(StopSettling {
            settle_s: self.required_f64("settle_s")?,
            residual_v: [
                self.required_f64("ux_residual_v")?,
                self.required_f64("uy_residual_v")?,
                self.required_f64("uz_residual_v")?,
            ],
            settled: self.number("settled", self.required("settled")?, "true or false")?,
        }))
    }
}

/// Parses a readings file. Rejects unknown and missing columns, bad cells (with line and
/// column), partial std triples and files without rows.
pub fn parse<R: Read>(reader: R) -> Result<ReadingsFile, ReadingsError> {
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let mut records = csv.records();
    let line_of = |record: &csv::StringRecord| record.position().map(|p| p.line()).unwrap_or(0);
    let header_record = match records.next() {
        None => return Err(ReadingsError::NoHeader),
        Some(result) => result.map_err(csv_error)?,
    };
    let header = Header::parse(&header_record, line_of(&header_record))?;
    let mut readings = Vec::new();
    let mut lines = Vec::new();
    for result in records {
        let record = result.map_err(csv_error)?;
        if record.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        let line = line_of(&record);
        let row = Row {
            record: &record,
            header: &header,
            line,
        };
        readings.push(row.reading()?);
        lines.push(line);
    }
    if readings.is_empty() {
        return Err(ReadingsError::NoRows);
    }
    Ok(ReadingsFile { readings, lines })
}

fn csv_error(error: csv::Error) -> ReadingsError {
    let line = error.position().map(|p| p.line()).unwrap_or(0);
    match error.into_kind() {
        csv::ErrorKind::Io(io) => ReadingsError::Io(io),
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => ReadingsError::Malformed {
            line,
            message: format!("{len} fields where the header has {expected_len}"),
        },
        csv::ErrorKind::Utf8 { .. } => ReadingsError::Malformed {
            line,
            message: "the line is not valid UTF-8".to_string(),
        },
        other => ReadingsError::Malformed {
            line,
            message: format!("{other:?}"),
        },
    }
}

/// Formats one reading as a CSV line (no newline) in the order of [`COLUMNS`].
pub fn format_row(r: &Reading) -> String {
    let settling = match &r.settling {
        Some(s) => format!(
            "{},{},{},{},{}",
            number(s.settle_s),
            number(s.residual_v[0]),
            number(s.residual_v[1]),
            number(s.residual_v[2]),
            s.settled
        ),
        None => ",,,,".to_string(),
    };
    format!("{},{settling}", format_legacy_row(r))
}

/// A number as the shortest text that reads back to the same `f64`: plain decimals, except
/// that a magnitude below 1e-7 (a residual of 3e-214 V would take 214 characters) or from
/// 1e16 up is written with an exponent (`3.1e-214`).
fn number(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-7..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// Formats one reading in the first [`LEGACY_COLUMNS`] columns only, for appending to a file
/// begun before the settling columns existed (its settling is not written).
pub fn format_legacy_row(r: &Reading) -> String {
    let opt = |v: Option<f64>| v.map(number).unwrap_or_default();
    let std = |c: usize| r.std_v.map(|s| number(s[c])).unwrap_or_default();
    let time = r.time_utc.as_deref().unwrap_or("");
    let time = if time.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", time.replace('"', "\"\""))
    } else {
        time.to_string()
    };
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.mounting,
        r.pass,
        r.position,
        number(r.phi_set_deg),
        opt(r.phi_read_deg),
        number(r.u_v[0]),
        number(r.u_v[1]),
        number(r.u_v[2]),
        std(0),
        std(1),
        std(2),
        r.n_samples,
        opt(r.temperature_c),
        time
    )
}

/// The header line (no newline).
pub fn header_line() -> String {
    COLUMNS.join(",")
}

/// The header line of files written before the settling columns (no newline).
pub fn legacy_header_line() -> String {
    COLUMNS[..LEGACY_COLUMNS].join(",")
}

/// Writes the header and every reading.
pub fn write<W: Write>(mut writer: W, readings: &[Reading]) -> std::io::Result<()> {
    writeln!(writer, "{}", header_line())?;
    for r in readings {
        writeln!(writer, "{}", format_row(r))?;
    }
    writer.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "\
# a comment
uz_v,mounting,pass,position,phi_set_deg,ux_v,uy_v
1.42,M1,1,1,0,0.07,0.19
0.41,M2,1,3,90.0,1.08,0.2
";

    #[test]
    fn settling_columns_read_back_and_older_files_still_read() {
        let legacy = format!(
            "{}\nM1,1,1,0,,0.07,0.19,1.42,,,,5,,\n",
            legacy_header_line()
        );
        let old = parse(legacy.as_bytes()).unwrap();
        assert_eq!(old.readings[0].settling, None);
        let mut r = old.readings[0].clone();
        r.settling = Some(StopSettling {
            settle_s: 41.5,
            residual_v: [1e-9, -2e-9, 0.0],
            settled: false,
        });
        let mut bytes = Vec::new();
        write(&mut bytes, std::slice::from_ref(&r)).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert!(text.ends_with(",41.5,1e-9,-2e-9,0,false\n"), "{text}");
        assert_eq!(parse(text.as_bytes()).unwrap().readings, vec![r.clone()]);
        assert_eq!(
            format!("{},", format_legacy_row(&r)),
            format_row(&r).split(",41.5").next().unwrap().to_string() + ","
        );
        let partial = format!(
            "{}\nM1,1,1,0,,0.07,0.19,1.42,,,,5,,,41.5,,,,true\n",
            header_line()
        );
        assert_eq!(
            err(&partial),
            "line 2: settle_s, ux_residual_v, uy_residual_v, uz_residual_v and settled must be all filled or all empty"
        );
        let bad = format!(
            "{}\nM1,1,1,0,,0.07,0.19,1.42,,,,5,,,41.5,0,0,0,maybe\n",
            header_line()
        );
        assert_eq!(
            err(&bad),
            "line 2, column settled: \"maybe\" is not true or false"
        );
    }

    #[test]
    fn columns_in_any_order_and_comments() {
        let file = parse(GOOD.as_bytes()).unwrap();
        assert_eq!(file.readings.len(), 2);
        assert_eq!(file.lines, vec![3, 4]);
        let r = &file.readings[1];
        assert_eq!(r.mounting, Mounting::M2);
        assert_eq!(r.u_v, [1.08, 0.2, 0.41]);
        assert_eq!(r.phi_read_deg, None);
        assert_eq!(r.n_samples, 1);
    }

    fn err(text: &str) -> String {
        parse(text.as_bytes()).unwrap_err().to_string()
    }

    #[test]
    fn each_bad_input_says_what_and_where() {
        assert!(err("").contains("empty"));
        assert!(err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\n").contains("no data rows"));
        assert!(
            err("mounting,pass,position,phi_set_deg,ux_v,uy_v\nM1,1,1,0,1,2\n")
                .contains("missing column \"uz_v\"")
        );
        assert!(
            err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v,volts\n")
                .contains("unknown column \"volts\"")
        );
        let bad = err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\nM1,1,1,0,abc,2,3\n");
        assert!(
            bad.contains("line 2, column ux_v") && bad.contains("\"abc\""),
            "{bad}"
        );
        let m4 = err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\nM4,1,1,0,1,2,3\n");
        assert!(
            m4.contains("column mounting") && m4.contains("M1, M2 or M3"),
            "{m4}"
        );
        let short = err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\nM1,1,1,0,1,2\n");
        assert!(
            short.contains("line 2") && short.contains("6 fields"),
            "{short}"
        );
        let partial = err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v,ux_std_v,uy_std_v,uz_std_v\nM1,1,1,0,1,2,3,1e-6,,\n");
        assert!(partial.contains("all filled or all empty"), "{partial}");
        let empty = err("mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\nM1,1,,0,1,2,3\n");
        assert!(empty.contains("column position: empty"), "{empty}");
    }

    #[test]
    fn nan_parses_as_a_number_for_the_solver_to_refuse() {
        let file = parse(
            "mounting,pass,position,phi_set_deg,ux_v,uy_v,uz_v\nM1,1,1,0,NaN,2,3\n".as_bytes(),
        )
        .unwrap();
        assert!(file.readings[0].u_v[0].is_nan());
    }
}
