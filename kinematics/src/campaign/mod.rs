//! Measurement campaign files: the CSV tables of `shared/spec/DATA.md`.
//!
//! A lab joins its CMM or laser-tracker export with the controller's encoder log into one
//! CSV, one row per measured pose. This module reads such a table into a [`Campaign`] (arm
//! measurements, PARAGRIP or serial robot) or a list of [`ObjectPoseReading`]s
//! (self-calibration), and writes a campaign back.
//!
//! The crate does no I/O (it builds for wasm32), so the reader takes the file's text and
//! returns data. It reports *every* problem of the file with its line and column, so that a
//! lab can fix a file in one pass, and returns nothing of a file that has any problem: an
//! identification run on half a file would silently give wrong parameters.
//!
//! The records come from the crate's one RFC 4180 reader ([`crate::records`]): comma-separated,
//! fields optionally in double quotes with `""` for a quote inside, quoted fields may span
//! lines, LF or CRLF line ends, a leading UTF-8 BOM is ignored.
//!
//! What the folder holds:
//! - this index: the campaign's types ([`Campaign`], [`Measurement`], [`Role`],
//!   [`JointLayout`], [`ObjectPoseReading`]), the spec's column names and limits, and the
//!   error list every reader of the crate collects into ([`CsvError`], `Errors`);
//! - `table.rs`: the header checked and classified, and the campaign's column plan;
//! - `read.rs`: the cells of a row read and checked, [`parse_campaign`];
//! - `selfcal.rs`: the self-calibration table, [`parse_selfcal`];
//! - `write.rs`: [`write_campaign`], the writer that round-trips with the reader.

use std::collections::HashMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::records::{read_records, Field, Record};

mod read;
mod selfcal;
mod table;
mod write;

pub use read::parse_campaign;
use read::*;
pub use selfcal::parse_selfcal;
use table::*;
pub use write::write_campaign;

/// What a measured pose is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Used to identify the model parameters.
    Identification,
    /// An EN ISO 9283 reference pose, used only for validation.
    Reference,
}

impl Role {
    /// The `role` column's text (DATA.md).
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Identification => "identification",
            Role::Reference => "reference",
        }
    }
}

/// Which joint columns the file has.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum JointLayout {
    /// PARAGRIP arm: phi0_deg, phi1_deg, phi4_deg
    Paragrip,
    /// Serial robot: q1_deg .. qN_deg (all of 1..=N present, N = the highest index found)
    Serial { joints: usize },
}

impl JointLayout {
    /// Number of joint columns of this layout.
    fn joint_count(&self) -> usize {
        match self {
            JointLayout::Paragrip => PARAGRIP_JOINTS.len(),
            JointLayout::Serial { joints } => *joints,
        }
    }

    /// Joint column names in layout order.
    fn joint_names(&self) -> Vec<String> {
        match self {
            JointLayout::Paragrip => PARAGRIP_JOINTS.iter().map(|s| s.to_string()).collect(),
            JointLayout::Serial { joints } => (1..=*joints).map(|k| format!("q{k}_deg")).collect(),
        }
    }

    /// Backlash direction column names, same order as the joints.
    fn dir_names(&self) -> Vec<String> {
        match self {
            JointLayout::Paragrip => PARAGRIP_DIRS.iter().map(|s| s.to_string()).collect(),
            JointLayout::Serial { joints } => (1..=*joints).map(|k| format!("dir_q{k}")).collect(),
        }
    }
}

/// One row of an arm measurement table: one measured pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// 1-based physical line number in the file (header is line 1)
    pub line: usize,
    pub arm: String,
    pub pose: String,
    /// Repeat number, 1-based; 1 when the file has no `cycle` column or the cell is empty.
    pub cycle: u32,
    pub role: Role,
    /// In layout order (phi0, phi1, phi4) or (q1..qN).
    pub joints_deg: Vec<f64>,
    pub position_mm: [f64; 3],
    /// rx_deg, ry_deg, rz_deg (serial robots only; all three or none)
    pub orientation_deg: Option<[f64; 3]>,
    pub t_s: Option<f64>,
    pub payload_kg: Option<f64>,
    /// dir_phi0, dir_phi1, dir_phi4 (Paragrip) or dir_q1..dir_qN (Serial); None when the
    /// column is absent or the cell empty; same length as joints_deg
    pub dir: Vec<Option<i8>>,
    pub temp_c: Option<f64>,
    /// Label of the instrument setup (`setup` column, trimmed); empty when the file has
    /// none or the cell is empty: the default setup.
    pub setup: String,
    /// Standard uncertainty of the measured position per axis (`sx_mm`, `sy_mm`, `sz_mm`),
    /// mm; None where unknown.
    pub std_mm: [Option<f64>; 3],
    /// Values of the extra columns, same order as [`Campaign::extra_columns`], as read.
    pub extra: Vec<String>,
}

/// A whole arm measurement file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Campaign {
    pub layout: JointLayout,
    /// Header as read (each name trimmed).
    pub columns: Vec<String>,
    /// Columns that are not in the spec, kept as metadata (the spec forbids dropping them).
    pub extra_columns: Vec<String>,
    pub rows: Vec<Measurement>,
}

impl Campaign {
    /// Distinct arm labels in order of first appearance.
    pub fn arms(&self) -> Vec<String> {
        let mut arms: Vec<String> = Vec::new();
        for row in &self.rows {
            if !arms.contains(&row.arm) {
                arms.push(row.arm.clone());
            }
        }
        arms
    }

    /// "phi0_deg", "phi1_deg", "phi4_deg" or "q1_deg", ..., "qN_deg".
    pub fn joint_column_names(&self) -> Vec<String> {
        self.layout.joint_names()
    }

    /// Appends the rows of `other`. Columns become the union (a row that lacks an extra
    /// column gets an empty value). Files of another joint layout are refused; repeated
    /// (arm, pose, cycle) rows are the caller's to prevent (the readers refuse them).
    pub fn append(&mut self, other: Campaign) -> Result<(), String> {
        if self.layout != other.layout {
            return Err("the campaign's files have different joint columns".into());
        }
        for col in &other.columns {
            if !self.columns.contains(col) {
                self.columns.push(col.clone());
            }
        }
        for col in &other.extra_columns {
            if !self.extra_columns.contains(col) {
                self.extra_columns.push(col.clone());
                for r in &mut self.rows {
                    r.extra.push(String::new());
                }
            }
        }
        for mut row in other.rows {
            let extra = self
                .extra_columns
                .iter()
                .map(|col| {
                    other
                        .extra_columns
                        .iter()
                        .position(|c| c == col)
                        .and_then(|i| row.extra.get(i).cloned())
                        .unwrap_or_default()
                })
                .collect();
            row.extra = extra;
            self.rows.push(row);
        }
        Ok(())
    }
}

/// One problem of a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CsvError {
    /// 1-based line number (0 when not about a line, e.g. empty file)
    pub line: usize,
    /// Column name when the error is about one.
    pub column: Option<String>,
    pub message: String,
}

impl fmt::Display for CsvError {
    /// `line 7, column phi1_deg: angle 400 outside [-360, 360]`
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, &self.column) {
            (0, None) => write!(f, "{}", self.message),
            (0, Some(column)) => write!(f, "column {column}: {}", self.message),
            (line, None) => write!(f, "line {line}: {}", self.message),
            (line, Some(column)) => write!(f, "line {line}, column {column}: {}", self.message),
        }
    }
}

impl std::error::Error for CsvError {}

/// One row of a self-calibration table: one arm in one object pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectPoseReading {
    pub line: usize,
    pub pose: String,
    pub arm: String,
    /// phi0, phi1, phi4
    pub joints_deg: [f64; 3],
    /// Measured wrist-joint angle.
    pub alpha_r_deg: f64,
    pub t_s: Option<f64>,
}

// ---------------------------------------------------------------------------------------
// Limits and column names of the spec
// ---------------------------------------------------------------------------------------

/// A file with more problems than this is not worth listing further.
const MAX_ERRORS: usize = 1000;
/// Angles beyond one turn either way are a unit or export mistake.
const ANGLE_LIMIT_DEG: f64 = 360.0;
/// "positions within 5 m of the origin".
const POSITION_LIMIT_MM: f64 = 5000.0;
/// No real serial chain has more joints; the cap keeps a typo like `q100000_deg` from
/// producing a flood of "missing column" errors.
const MAX_SERIAL_JOINTS: usize = 64;
/// Longest cell text quoted back in a message.
const SHOWN_CHARS: usize = 40;

const PARAGRIP_JOINTS: [&str; 3] = ["phi0_deg", "phi1_deg", "phi4_deg"];
const PARAGRIP_DIRS: [&str; 3] = ["dir_phi0", "dir_phi1", "dir_phi4"];
const POSITION: [&str; 3] = ["x_mm", "y_mm", "z_mm"];
const ORIENTATION: [&str; 3] = ["rx_deg", "ry_deg", "rz_deg"];
/// Columns every arm table may have, whatever its joints.
const COMMON: [&str; 14] = [
    "arm",
    "pose",
    "cycle",
    "role",
    "x_mm",
    "y_mm",
    "z_mm",
    "t_s",
    "payload_kg",
    "temp_c",
    "setup",
    "sx_mm",
    "sy_mm",
    "sz_mm",
];
const STD: [&str; 3] = ["sx_mm", "sy_mm", "sz_mm"];

// ---------------------------------------------------------------------------------------
// Error collection
// ---------------------------------------------------------------------------------------

/// Collects the problems of one file, keeping at most [`MAX_ERRORS`] of them (the last
/// place says that more were left out).
#[derive(Default)]
pub(crate) struct Errors {
    list: Vec<CsvError>,
    overflow: bool,
}

impl Errors {
    pub(crate) fn push(&mut self, line: usize, column: Option<&str>, message: impl Into<String>) {
        if self.list.len() + 1 < MAX_ERRORS {
            self.list.push(CsvError {
                line,
                column: column.map(str::to_string),
                message: message.into(),
            });
        } else {
            self.overflow = true;
        }
    }

    /// True once no further error can be recorded: reading on would be wasted work.
    pub(crate) fn is_full(&self) -> bool {
        self.overflow
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.list.is_empty() && !self.overflow
    }

    pub(crate) fn finish(mut self) -> Vec<CsvError> {
        if self.overflow {
            let kept = self.list.len();
            self.list.push(CsvError {
                line: 0,
                column: None,
                message: format!("more than {kept} errors; only the first {kept} are listed"),
            });
        }
        self.list
    }
}

/// Cell text for a message, shortened (on a char boundary) so that a huge cell does not
/// swamp the error list.
pub(crate) fn shown(text: &str) -> String {
    let mut chars = text.chars();
    let head: String = chars.by_ref().take(SHOWN_CHARS).collect();
    if chars.next().is_some() {
        format!("{head}...")
    } else {
        head
    }
}

/// A number cell of any table: `Ok(None)` when empty, the finite value, or the message
/// (with a hint when a decimal comma was used).
pub(crate) fn number_cell(text: &str) -> Result<Option<f64>, String> {
    let text = text.trim();
    if text.is_empty() {
        return Ok(None);
    }
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(_) => Err(format!("{:?} is not a finite number", shown(text))),
        Err(_) => {
            let hint = if text.contains(',') && text.replace(',', ".").parse::<f64>().is_ok() {
                " (the decimal separator must be '.')"
            } else {
                ""
            };
            Err(format!("{:?} is not a number{hint}", shown(text)))
        }
    }
}

/// The header of a comma-separated table and the records after it.
pub(crate) struct TableStart {
    /// Line of the header.
    pub line: usize,
    pub names: Vec<String>,
    /// Name -> position of its first occurrence (empty names left out).
    pub index: HashMap<String, usize>,
    pub records: std::vec::IntoIter<Record>,
}

/// What every comma-separated table of the crate checks first (the campaign and the
/// measurement tables): a leading BOM dropped, an empty file, an unreadable header, another
/// delimiter (one unquoted header field holding a `;` or a tab) end the reading with the
/// error; empty and repeated names are errors that do not ([`header_index`]).
pub(crate) fn table_start(text: &str, errors: &mut Errors) -> Option<TableStart> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.trim().is_empty() {
        errors.push(0, None, "empty file");
        return None;
    }
    // Line ends of CR alone (classic Mac OS, some instrument exports) would make the whole
    // file one header line of repeated names: say what it is instead.
    if !text.contains('\n') && text.trim_end().contains('\r') {
        errors.push(
            1,
            None,
            "the line ends are CR alone (classic Mac OS); save the file with LF or CRLF line ends",
        );
        return None;
    }
    let mut records = read_records(text, ',').into_iter();
    let header = records.next()?;
    if let Some(e) = &header.error {
        errors.push(e.line, None, format!("header: {}", e.message));
        return None;
    }
    if let [only] = header.fields.as_slice() {
        let found = if only.quoted {
            None
        } else if only.text.contains(';') {
            Some("';'")
        } else if only.text.contains('\t') {
            Some("a tab")
        } else {
            None
        };
        if let Some(found) = found {
            errors.push(
                header.line,
                None,
                format!("the delimiter must be a comma; found {found}"),
            );
            return None;
        }
    }
    let names: Vec<String> = header
        .fields
        .iter()
        .map(|f| f.text.trim().to_string())
        .collect();
    let index = header_index(&names, header.line, errors);
    Some(TableStart {
        line: header.line,
        names,
        index,
        records,
    })
}

/// Column name to index for a header row; an empty or repeated name is an error on the
/// header's line (the campaign reader and the raw-measurement tables share it).
pub(crate) fn header_index(
    names: &[String],
    line: usize,
    errors: &mut Errors,
) -> HashMap<String, usize> {
    let mut index = HashMap::new();
    for (i, name) in names.iter().enumerate() {
        if name.is_empty() {
            errors.push(
                line,
                None,
                format!("column {} of the header has no name", i + 1),
            );
            continue;
        }
        match index.get(name) {
            Some(&first) => errors.push(
                line,
                Some(name),
                format!(
                    "duplicate column name (columns {} and {})",
                    first + 1,
                    i + 1
                ),
            ),
            None => {
                index.insert(name.clone(), i);
            }
        }
    }
    index
}

#[cfg(test)]
mod tests;
