//! The samples CSV: one static calibration sample a row, read straight into a [`SampleSet`].
//!
//! The file has a header row naming its columns; the reader takes the nine of
//! [`SAMPLES_CSV_COLUMNS`] (the flange orientation in the base as a UR rotation vector
//! `tcp_rx, tcp_ry, tcp_rz` in rad, and the raw reading `fx, fy, fz` in N, `tx, ty, tz` in N·m)
//! in any order and ignores the others, so a wide export reads as it is.
//!
//! Streaming: each row goes straight into the fit's [`SampleSet`] (120 bytes a row), so nothing
//! else grows with the input, and a line is refused past [`SAMPLES_CSV_MAX_LINE_BYTES`] before it
//! is held in memory (every line reader has a maximum). Errors name the data row (0-based, as
//! outliers are reported), the line (1-based, the header is line 1), the column and the value.
//!
//! The header is parsed by the `csv` crate (quoted names allowed). The data rows are numbers
//! only, so they are split here: a line at a time, fields at commas, each trimmed of whitespace
//! and of one pair of enclosing quotes; a row whose field count differs from the header's is an
//! error; blank lines are skipped; each field is parsed from its bytes by `fast-float2` (no
//! UTF-8 pass). `str::parse` with its UTF-8 check, and before it the `csv` crate's general record
//! machinery (quoting state machine, per-field trimming and UTF-8 checks), dominated the profile
//! of a large calibration (issue 14).

use std::io::{BufRead, Read as _};

use nalgebra::{UnitQuaternion, Vector3};

use crate::{CalibError, Sample, SampleSet, Wrench};

/// Columns read from a samples CSV, in [`Sample`] order: the rotation vector of
/// `base_from_flange` (rad), then the raw force (N) and torque (N·m) in the sensor frame.
pub const SAMPLES_CSV_COLUMNS: [&str; 9] = [
    "tcp_rx", "tcp_ry", "tcp_rz", "fx", "fy", "fz", "tx", "ty", "tz",
];

/// Longest line a samples CSV may have, bytes: a row of the 12 columns is about 300 bytes, and
/// a wide export with extra columns stays far below this.
pub const SAMPLES_CSV_MAX_LINE_BYTES: usize = 1 << 20;

/// Why a samples CSV could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SamplesCsvError {
    /// The input failed while a line was read.
    #[error("{}line {line}: cannot read", row_prefix(*row))]
    Read {
        /// The data row being read; `None` for the header.
        row: Option<usize>,
        /// The line, 1-based.
        line: usize,
        /// The reader's error.
        #[source]
        source: std::io::Error,
    },
    /// A line longer than [`SAMPLES_CSV_MAX_LINE_BYTES`].
    #[error(
        "{}line {line} is longer than {} MiB: not a samples CSV",
        row_prefix(*row),
        max_bytes >> 20
    )]
    LineTooLong {
        /// The data row being read; `None` for the header.
        row: Option<usize>,
        /// The line, 1-based.
        line: usize,
        /// The limit, bytes.
        max_bytes: usize,
    },
    /// The header row is not CSV.
    #[error("cannot read the header row")]
    Header {
        /// The `csv` crate's error.
        #[source]
        source: csv::Error,
    },
    /// A column the fit needs is not in the header.
    #[error("missing column `{name}` (header has: {header})")]
    MissingColumn {
        /// The missing column.
        name: &'static str,
        /// The header's names, joined with commas.
        header: String,
    },
    /// A field is not a decimal number.
    #[error("data row {row} (line {line}), column `{column}`: {value:?} is not a number")]
    NotANumber {
        /// The data row, 0-based.
        row: usize,
        /// The line, 1-based.
        line: usize,
        /// The column's name.
        column: &'static str,
        /// The field, trimmed (invalid UTF-8 replaced).
        value: String,
    },
    /// A field is NaN or infinite (or overflows to infinity).
    #[error("data row {row} (line {line}), column `{column}`: {value:?} is not finite")]
    NotFinite {
        /// The data row, 0-based.
        row: usize,
        /// The line, 1-based.
        line: usize,
        /// The column's name.
        column: &'static str,
        /// The field, trimmed.
        value: String,
    },
    /// A row with another number of fields than the header.
    #[error(
        "data row {row} (line {line}): malformed CSV: {fields} fields, the header has \
         {header_fields}"
    )]
    FieldCount {
        /// The data row, 0-based.
        row: usize,
        /// The line, 1-based.
        line: usize,
        /// Fields in the row.
        fields: usize,
        /// Fields in the header.
        header_fields: usize,
    },
    /// The sample set refused the row.
    #[error("data row {row} (line {line})")]
    Sample {
        /// The data row, 0-based.
        row: usize,
        /// The line, 1-based.
        line: usize,
        /// Why [`SampleSet::push`] refused it.
        #[source]
        source: CalibError,
    },
}

fn row_prefix(row: Option<usize>) -> String {
    row.map(|row| format!("data row {row}: "))
        .unwrap_or_default()
}

/// Reads one line (with its `\n`) into `buf`, at most [`SAMPLES_CSV_MAX_LINE_BYTES`]; 0 at the
/// end. `row` is the data row the line would be, for the error.
fn read_line(
    input: &mut impl BufRead,
    buf: &mut Vec<u8>,
    row: Option<usize>,
    line: usize,
) -> Result<usize, SamplesCsvError> {
    let read = input
        .take(SAMPLES_CSV_MAX_LINE_BYTES as u64 + 1)
        .read_until(b'\n', buf)
        .map_err(|source| SamplesCsvError::Read { row, line, source })?;
    if buf.len() > SAMPLES_CSV_MAX_LINE_BYTES {
        return Err(SamplesCsvError::LineTooLong {
            row,
            line,
            max_bytes: SAMPLES_CSV_MAX_LINE_BYTES,
        });
    }
    Ok(read)
}

/// Reads a samples CSV (see the module doc) from `input`, streaming. A large buffer (1 MiB)
/// around a file keeps the reads few.
///
/// ```
/// let csv = "tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,-9.8,0,0,0\n";
/// let samples = peghole_ft_calib::read_samples_csv(csv.as_bytes())?;
/// assert_eq!(samples.len(), 1);
///
/// let bad = "tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,1x3,0,0,0\n";
/// let err = peghole_ft_calib::read_samples_csv(bad.as_bytes()).unwrap_err();
/// assert_eq!(err.to_string(), "data row 0 (line 2), column `fz`: \"1x3\" is not a number");
/// # Ok::<(), peghole_ft_calib::SamplesCsvError>(())
/// ```
pub fn read_samples_csv(mut input: impl BufRead) -> Result<SampleSet, SamplesCsvError> {
    let mut line_bytes = Vec::new();
    read_line(&mut input, &mut line_bytes, None, 1)?;
    let headers = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .from_reader(line_bytes.as_slice())
        .byte_records()
        .next()
        .transpose()
        .map_err(|source| SamplesCsvError::Header { source })?
        .unwrap_or_default();
    let mut index = [0usize; 9];
    for (slot, name) in index.iter_mut().zip(SAMPLES_CSV_COLUMNS) {
        *slot = headers
            .iter()
            .position(|h| h == name.as_bytes())
            .ok_or_else(|| SamplesCsvError::MissingColumn {
                name,
                header: headers
                    .iter()
                    .map(String::from_utf8_lossy)
                    .collect::<Vec<_>>()
                    .join(","),
            })?;
    }
    // Column of the input → slot in `v` (or none: a column the fit does not read).
    let mut slot_of_column = vec![None; headers.len()];
    for (slot, &col) in index.iter().enumerate() {
        slot_of_column[col] = Some(slot);
    }
    let mut samples = SampleSet::default();
    let mut row = 0usize;
    let mut line = 1usize;
    loop {
        line_bytes.clear();
        let read = read_line(&mut input, &mut line_bytes, Some(row), line + 1)?;
        if read == 0 {
            break;
        }
        line += 1;
        let text = line_bytes.trim_ascii();
        if text.is_empty() {
            continue;
        }
        let mut v = [0.0_f64; 9];
        let mut fields = 0usize;
        for (col, field) in text.split(|&b| b == b',').enumerate() {
            fields += 1;
            let Some(&Some(slot)) = slot_of_column.get(col) else {
                continue;
            };
            let mut field = field.trim_ascii();
            if let [b'"', inner @ .., b'"'] = field {
                field = inner.trim_ascii();
            }
            let column = SAMPLES_CSV_COLUMNS[slot];
            let value = || String::from_utf8_lossy(field).into_owned();
            let parsed: f64 =
                fast_float2::parse(field).map_err(|_| SamplesCsvError::NotANumber {
                    row,
                    line,
                    column,
                    value: value(),
                })?;
            if !parsed.is_finite() {
                return Err(SamplesCsvError::NotFinite {
                    row,
                    line,
                    column,
                    value: value(),
                });
            }
            v[slot] = parsed;
        }
        if fields != headers.len() {
            return Err(SamplesCsvError::FieldCount {
                row,
                line,
                fields,
                header_fields: headers.len(),
            });
        }
        samples
            .push(&Sample {
                base_from_flange_rotation: UnitQuaternion::from_scaled_axis(Vector3::new(
                    v[0], v[1], v[2],
                )),
                wrench_raw_in_sensor: Wrench::from_array([v[3], v[4], v[5], v[6], v[7], v[8]]),
            })
            .map_err(|source| SamplesCsvError::Sample { row, line, source })?;
        row += 1;
    }
    Ok(samples)
}
