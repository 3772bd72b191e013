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
//! There is no csv crate in the dependency set, so a small RFC 4180 reader lives here:
//! comma-separated, fields optionally in double quotes with `""` for a quote inside, quoted
//! fields may span lines, LF or CRLF line ends, a leading UTF-8 BOM is ignored.

use std::collections::HashMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::records::{read_records, Field, Record};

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
    fn as_str(self) -> &'static str {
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

// ---------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------

/// A column of the header: its name and position.
#[derive(Debug, Clone)]
struct Col {
    name: String,
    index: usize,
}

/// The file split into a checked header and the data records.
struct Table {
    header_line: usize,
    names: Vec<String>,
    /// Name -> position of its first occurrence (empty names are left out).
    index: HashMap<String, usize>,
    rows: Vec<Record>,
}

impl Table {
    fn col(&self, name: &str) -> Option<Col> {
        self.index.get(name).map(|&index| Col {
            name: name.to_string(),
            index,
        })
    }

    /// A required column, or an error on the header line naming it.
    fn required(&self, name: &str, errors: &mut Errors) -> Option<Col> {
        let col = self.col(name);
        if col.is_none() {
            errors.push(self.header_line, Some(name), self.missing_message(name));
        }
        col
    }

    /// "missing required column", with a hint when the name is there in other case.
    fn missing_message(&self, name: &str) -> String {
        match self.names.iter().find(|n| n.to_lowercase() == name) {
            Some(found) => format!(
                "missing required column (found {:?}; column names are lower case)",
                shown(found)
            ),
            None => "missing required column".to_string(),
        }
    }

    /// The fields of a data record, or None after reporting why the record is unusable.
    fn cells<'r>(&self, record: &'r Record, errors: &mut Errors) -> Option<&'r [Field]> {
        if let Some(e) = &record.error {
            let column = self.names.get(e.field).map(String::as_str);
            errors.push(e.line, column, e.message.clone());
            return None;
        }
        if record.fields.len() != self.names.len() {
            errors.push(
                record.line,
                None,
                format!(
                    "row has {} fields but the header has {}",
                    record.fields.len(),
                    self.names.len()
                ),
            );
            return None;
        }
        Some(&record.fields)
    }
}

/// The steps every table shares: BOM, empty file, header (delimiter, empty and duplicate
/// names), presence of data rows. None when nothing further can be checked.
fn read_table(text: &str, errors: &mut Errors) -> Option<Table> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.trim().is_empty() {
        errors.push(0, None, "empty file");
        return None;
    }
    let mut records = read_records(text, ',').into_iter();
    let header = records.next()?;
    if let Some(e) = &header.error {
        errors.push(e.line, None, format!("header: {}", e.message));
        return None;
    }
    if let [only] = header.fields.as_slice() {
        if !only.quoted {
            let found = if only.text.contains(';') {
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
    }

    let names: Vec<String> = header
        .fields
        .iter()
        .map(|f| f.text.trim().to_string())
        .collect();
    let index = header_index(&names, header.line, errors);

    let rows: Vec<Record> = records.collect();
    if rows.is_empty() {
        errors.push(header.line, None, "no data rows");
    }
    Some(Table {
        header_line: header.line,
        names,
        index,
        rows,
    })
}

/// The number in `q12_deg` (prefix "q", suffix "_deg") or `dir_q3` (prefix "dir_q").
/// None: not a joint name at all (kept as an extra column). Some(Err): looks like one but
/// the index is not 1..=MAX_SERIAL_JOINTS written plainly.
fn joint_index(name: &str, prefix: &str, suffix: &str) -> Option<Result<usize, String>> {
    let digits = name.strip_prefix(prefix)?.strip_suffix(suffix)?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let plain = !digits.starts_with('0');
    match digits.parse::<usize>() {
        Ok(k) if plain && (1..=MAX_SERIAL_JOINTS).contains(&k) => Some(Ok(k)),
        _ => Some(Err(format!(
            "not a valid joint column: joints are numbered 1 to {MAX_SERIAL_JOINTS} without leading zeros"
        ))),
    }
}

/// What a header name means in an arm table.
enum Kind {
    Common,
    ParagripJoint,
    ParagripDir,
    Orientation,
    SerialJoint(usize),
    SerialDir(usize),
    BadJoint(String),
    Extra,
}

fn classify(name: &str) -> Kind {
    if COMMON.contains(&name) {
        Kind::Common
    } else if PARAGRIP_JOINTS.contains(&name) {
        Kind::ParagripJoint
    } else if PARAGRIP_DIRS.contains(&name) {
        Kind::ParagripDir
    } else if ORIENTATION.contains(&name) {
        Kind::Orientation
    } else if let Some(k) = joint_index(name, "q", "_deg") {
        k.map_or_else(Kind::BadJoint, Kind::SerialJoint)
    } else if let Some(k) = joint_index(name, "dir_q", "") {
        k.map_or_else(Kind::BadJoint, Kind::SerialDir)
    } else {
        Kind::Extra
    }
}

/// Where each value of an arm table is, worked out once from the header. A column that is
/// required but missing is None here (and already reported).
struct CampaignPlan {
    layout: Option<JointLayout>,
    arm: Option<Col>,
    pose: Option<Col>,
    cycle: Option<Col>,
    role: Option<Col>,
    joints: Vec<Option<Col>>,
    position: [Option<Col>; 3],
    /// Some when the file has orientation columns (serial robots only).
    orientation: Option<[Option<Col>; 3]>,
    t_s: Option<Col>,
    payload_kg: Option<Col>,
    temp_c: Option<Col>,
    setup: Option<Col>,
    std: [Option<Col>; 3],
    dirs: Vec<Option<Col>>,
    extras: Vec<Col>,
}

fn plan_campaign(table: &Table, errors: &mut Errors) -> CampaignPlan {
    let line = table.header_line;
    let mut paragrip = false;
    let mut serial: Vec<(usize, String)> = Vec::new();
    let mut serial_dirs: Vec<(usize, String)> = Vec::new();
    let mut paragrip_dirs: Vec<String> = Vec::new();
    let mut orientation: Vec<String> = Vec::new();
    let mut extras = Vec::new();

    for (i, name) in table.names.iter().enumerate() {
        // Empty and repeated names were reported by read_table.
        if table.index.get(name) != Some(&i) {
            continue;
        }
        match classify(name) {
            Kind::Common => {}
            Kind::ParagripJoint => paragrip = true,
            Kind::ParagripDir => paragrip_dirs.push(name.clone()),
            Kind::Orientation => orientation.push(name.clone()),
            Kind::SerialJoint(k) => serial.push((k, name.clone())),
            Kind::SerialDir(k) => serial_dirs.push((k, name.clone())),
            Kind::BadJoint(message) => errors.push(line, Some(name), message),
            Kind::Extra => extras.push(Col {
                name: name.clone(),
                index: i,
            }),
        }
    }

    let arm = table.required("arm", errors);
    let pose = table.required("pose", errors);
    let role = table.required("role", errors);

    let layout = match (paragrip, serial.first()) {
        (true, Some((_, first_q))) => {
            errors.push(
                line,
                Some(first_q),
                "the file has both PARAGRIP joint columns (phi0_deg, phi1_deg, phi4_deg) and \
                 serial-robot joint columns (q1_deg ...); a file has one kind",
            );
            None
        }
        (true, None) => Some(JointLayout::Paragrip),
        (false, Some(_)) => {
            let joints = serial.iter().map(|(k, _)| *k).max().unwrap_or(0);
            Some(JointLayout::Serial { joints })
        }
        (false, None) => {
            // Neither kind: a PARAGRIP arm is this project's default, so name its columns.
            for name in PARAGRIP_JOINTS {
                table.required(name, errors);
            }
            None
        }
    };

    let mut joints = Vec::new();
    let mut dirs = Vec::new();
    let mut orientation_cols = None;
    if let Some(layout) = &layout {
        joints = layout
            .joint_names()
            .iter()
            .map(|n| table.required(n, errors))
            .collect();
        dirs = layout.dir_names().iter().map(|n| table.col(n)).collect();
        match layout {
            JointLayout::Paragrip => {
                let serial_only = orientation.iter().chain(serial_dirs.iter().map(|(_, n)| n));
                for name in serial_only {
                    errors.push(
                        line,
                        Some(name),
                        "column is for serial robots (q*_deg joints); this file has \
                         PARAGRIP joints phi0_deg, phi1_deg, phi4_deg",
                    );
                }
            }
            JointLayout::Serial { joints: n } => {
                for name in &paragrip_dirs {
                    errors.push(
                        line,
                        Some(name),
                        "column is for PARAGRIP arms; this file has q*_deg joints, use dir_q1 ...",
                    );
                }
                for (k, name) in &serial_dirs {
                    if k > n {
                        errors.push(
                            line,
                            Some(name),
                            format!("no joint column q{k}_deg for this direction column"),
                        );
                    }
                }
                if !orientation.is_empty() {
                    let cols = ORIENTATION.map(|name| {
                        let col = table.col(name);
                        if col.is_none() {
                            errors.push(
                                line,
                                Some(name),
                                "missing column: the orientation needs rx_deg, ry_deg and \
                                 rz_deg together",
                            );
                        }
                        col
                    });
                    orientation_cols = Some(cols);
                }
            }
        }
    }

    let position = POSITION.map(|name| table.required(name, errors));

    CampaignPlan {
        layout,
        arm,
        pose,
        cycle: table.col("cycle"),
        role,
        joints,
        position,
        orientation: orientation_cols,
        t_s: table.col("t_s"),
        payload_kg: table.col("payload_kg"),
        temp_c: table.col("temp_c"),
        setup: table.col("setup"),
        std: STD.map(|name| table.col(name)),
        dirs,
        extras,
    }
}

// ---------------------------------------------------------------------------------------
// Cells
// ---------------------------------------------------------------------------------------

/// The cells of one data row, with the checks every table applies. A failed check records
/// an error and clears `ok`; the row is then not kept.
struct Row<'r, 'e> {
    line: usize,
    cells: &'r [Field],
    errors: &'e mut Errors,
    ok: bool,
}

impl<'r> Row<'r, '_> {
    fn fail(&mut self, col: &Col, message: String) {
        self.ok = false;
        self.errors.push(self.line, Some(&col.name), message);
    }

    fn raw(&self, col: &Col) -> &'r str {
        self.cells.get(col.index).map_or("", |f| f.text.as_str())
    }

    /// A non-empty label (arm, pose). A missing column makes the row unusable.
    fn label(&mut self, col: Option<&Col>) -> Option<String> {
        let Some(col) = col else {
            self.ok = false;
            return None;
        };
        let text = self.raw(col).trim();
        if text.is_empty() {
            self.fail(col, format!("{} label is empty", col.name));
            return None;
        }
        Some(text.to_string())
    }

    /// A finite number; an empty cell is an error only when `required`.
    fn number(&mut self, col: &Col, required: bool) -> Option<f64> {
        let text = self.raw(col).trim();
        if text.is_empty() {
            if required {
                self.fail(col, "empty cell; a number is required".into());
            }
            return None;
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Some(v),
            Ok(_) => {
                self.fail(col, format!("{:?} is not a finite number", shown(text)));
                None
            }
            Err(_) => {
                let hint = if text.contains(',') && text.replace(',', ".").parse::<f64>().is_ok() {
                    " (the decimal separator must be '.')"
                } else {
                    ""
                };
                self.fail(col, format!("{:?} is not a number{hint}", shown(text)));
                None
            }
        }
    }

    fn required_number(&mut self, col: Option<&Col>) -> Option<f64> {
        match col {
            Some(col) => self.number(col, true),
            None => {
                self.ok = false;
                None
            }
        }
    }

    fn optional_number(&mut self, col: Option<&Col>) -> Option<f64> {
        col.and_then(|col| self.number(col, false))
    }

    /// An angle in [-360, 360] degrees.
    fn angle(&mut self, col: Option<&Col>, required: bool) -> Option<f64> {
        let Some(col) = col else {
            if required {
                self.ok = false;
            }
            return None;
        };
        let v = self.number(col, required)?;
        if !(-ANGLE_LIMIT_DEG..=ANGLE_LIMIT_DEG).contains(&v) {
            self.fail(
                col,
                format!("angle {v} outside [-{ANGLE_LIMIT_DEG}, {ANGLE_LIMIT_DEG}]"),
            );
            return None;
        }
        Some(v)
    }

    /// x, y, z within 5 m of the origin. Reported on the axis that alone is too far, or
    /// on x_mm when only the norm is.
    fn position(&mut self, cols: &[Option<Col>; 3]) -> Option<[f64; 3]> {
        let x = self.required_number(cols[0].as_ref());
        let y = self.required_number(cols[1].as_ref());
        let z = self.required_number(cols[2].as_ref());
        let p = [x?, y?, z?];
        let norm = p[0].hypot(p[1]).hypot(p[2]);
        if norm <= POSITION_LIMIT_MM {
            return Some(p);
        }
        let mut worst = 0;
        for axis in 1..3 {
            if p[axis].abs() > p[worst].abs() {
                worst = axis;
            }
        }
        let (axis, message) = if p[worst].abs() > POSITION_LIMIT_MM {
            (
                worst,
                format!(
                    "{} {} mm is beyond {POSITION_LIMIT_MM} mm from the origin",
                    POSITION[worst], p[worst]
                ),
            )
        } else {
            (
                0,
                format!(
                    "position ({}, {}, {}) is {norm:.1} mm from the origin, beyond {POSITION_LIMIT_MM} mm",
                    p[0], p[1], p[2]
                ),
            )
        };
        if let Some(col) = &cols[axis] {
            self.fail(col, message);
        }
        None
    }

    /// A positive integer; 1 when the column is absent or the cell empty.
    fn cycle(&mut self, col: Option<&Col>) -> Option<u32> {
        let Some(col) = col else { return Some(1) };
        let text = self.raw(col).trim();
        if text.is_empty() {
            return Some(1);
        }
        let parsed = if text.bytes().all(|b| b.is_ascii_digit()) {
            text.parse::<u32>().ok().filter(|&c| c > 0)
        } else {
            None
        };
        if parsed.is_none() {
            self.fail(
                col,
                format!("cycle must be a positive integer, got {:?}", shown(text)),
            );
        }
        parsed
    }

    fn role(&mut self, col: Option<&Col>) -> Option<Role> {
        let Some(col) = col else {
            self.ok = false;
            return None;
        };
        match self.raw(col).trim() {
            "identification" => Some(Role::Identification),
            "reference" => Some(Role::Reference),
            other => {
                let message = format!(
                    "role must be \"identification\" or \"reference\", got {:?}",
                    shown(other)
                );
                self.fail(col, message);
                None
            }
        }
    }

    /// +1, 1 or -1; None when the column is absent or the cell empty.
    fn dir(&mut self, col: Option<&Col>) -> Option<i8> {
        let col = col?;
        match self.raw(col).trim() {
            "" => None,
            "+1" | "1" => Some(1),
            "-1" => Some(-1),
            other => {
                let message = format!("direction must be +1 or -1, got {:?}", shown(other));
                self.fail(col, message);
                None
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Arm measurements
// ---------------------------------------------------------------------------------------

/// The identity of a row: no two rows may share it.
type RowKey = (String, String, u32);

/// Reads one data row of an arm table. Returns the row's (arm, pose, cycle) when those
/// three are valid (for the duplicate check, even if other cells are bad) and the
/// measurement when the whole row is valid.
fn parse_measurement(
    plan: &CampaignPlan,
    line: usize,
    cells: &[Field],
    errors: &mut Errors,
) -> (Option<RowKey>, Option<Measurement>) {
    let mut row = Row {
        line,
        cells,
        errors,
        ok: true,
    };
    let arm = row.label(plan.arm.as_ref());
    let pose = row.label(plan.pose.as_ref());
    let cycle = row.cycle(plan.cycle.as_ref());
    let role = row.role(plan.role.as_ref());
    let joints: Vec<Option<f64>> = plan
        .joints
        .iter()
        .map(|col| row.angle(col.as_ref(), true))
        .collect();
    let position = row.position(&plan.position);
    let orientation = match &plan.orientation {
        None => None,
        Some(cols) => {
            let angles = [
                row.angle(cols[0].as_ref(), false),
                row.angle(cols[1].as_ref(), false),
                row.angle(cols[2].as_ref(), false),
            ];
            let empty: Vec<&Col> = cols
                .iter()
                .flatten()
                .filter(|col| row.raw(col).trim().is_empty())
                .collect();
            if !empty.is_empty() && empty.len() < 3 {
                for col in empty {
                    row.fail(
                        col,
                        "empty cell; rx_deg, ry_deg and rz_deg are given all three or none".into(),
                    );
                }
            }
            match angles {
                [Some(rx), Some(ry), Some(rz)] => Some([rx, ry, rz]),
                _ => None,
            }
        }
    };
    let t_s = row.optional_number(plan.t_s.as_ref());
    let payload_kg = row.optional_number(plan.payload_kg.as_ref());
    if let (Some(kg), Some(col)) = (payload_kg, &plan.payload_kg) {
        if kg < 0.0 {
            row.fail(col, format!("payload {kg} kg is negative"));
        }
    }
    let dir: Vec<Option<i8>> = plan.dirs.iter().map(|col| row.dir(col.as_ref())).collect();
    let temp_c = row.optional_number(plan.temp_c.as_ref());
    let setup = plan
        .setup
        .as_ref()
        .map(|col| row.raw(col).trim().to_string())
        .unwrap_or_default();
    let std_mm = [0, 1, 2].map(|k| {
        let col = plan.std[k].as_ref()?;
        let v = row.optional_number(Some(col))?;
        if v > 0.0 {
            Some(v)
        } else {
            row.fail(
                col,
                format!("uncertainty {v} mm: must be > 0 (leave the cell empty when unknown)"),
            );
            None
        }
    });
    let extra: Vec<String> = plan
        .extras
        .iter()
        .map(|col| row.raw(col).to_string())
        .collect();

    let key = match (&arm, &pose, cycle) {
        (Some(arm), Some(pose), Some(cycle)) => Some((arm.clone(), pose.clone(), cycle)),
        _ => None,
    };
    if !row.ok {
        return (key, None);
    }
    let (Some(arm), Some(pose), Some(cycle), Some(role), Some(position_mm)) =
        (arm, pose, cycle, role, position)
    else {
        return (key, None);
    };
    let Some(joints_deg) = joints.into_iter().collect::<Option<Vec<f64>>>() else {
        return (key, None);
    };
    let measurement = Measurement {
        line,
        arm,
        pose,
        cycle,
        role,
        joints_deg,
        position_mm,
        orientation_deg: orientation,
        t_s,
        payload_kg,
        dir,
        temp_c,
        setup,
        std_mm,
        extra,
    };
    (key, Some(measurement))
}

/// Reads an arm measurement table (PARAGRIP or serial robot, see `DATA.md`).
///
/// Returns every problem of the file (at most 1000) and none of its rows when there is
/// any; blank lines are skipped but counted in line numbers.
pub fn parse_campaign(text: &str) -> Result<Campaign, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let plan = plan_campaign(&table, &mut errors);

    let mut rows = Vec::new();
    let mut seen: HashMap<RowKey, usize> = HashMap::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let Some(cells) = table.cells(record, &mut errors) else {
            continue;
        };
        let (key, measurement) = parse_measurement(&plan, record.line, cells, &mut errors);
        if let Some(key) = key {
            if let Some(&first) = seen.get(&key) {
                let (arm, pose, cycle) = &key;
                errors.push(
                    record.line,
                    Some("pose"),
                    format!("arm {arm:?}, pose {pose:?}, cycle {cycle} is already on line {first}"),
                );
                continue;
            }
            seen.insert(key, record.line);
        }
        rows.extend(measurement);
    }

    match plan.layout {
        Some(layout) if errors.is_empty() => Ok(Campaign {
            layout,
            columns: table.names,
            extra_columns: plan.extras.into_iter().map(|col| col.name).collect(),
            rows,
        }),
        _ => Err(errors.finish()),
    }
}

// ---------------------------------------------------------------------------------------
// Self-calibration
// ---------------------------------------------------------------------------------------

/// Reads a self-calibration table: `pose, arm, phi0_deg, phi1_deg, phi4_deg, alpha_r_deg`,
/// optional `t_s`, one row per arm in each object pose; no two rows with the same
/// (pose, arm). Same rules as [`parse_campaign`].
///
/// [`ObjectPoseReading`] has no place for other columns, so they are accepted and not
/// returned.
pub fn parse_selfcal(text: &str) -> Result<Vec<ObjectPoseReading>, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let pose_col = table.required("pose", &mut errors);
    let arm_col = table.required("arm", &mut errors);
    let joint_cols = PARAGRIP_JOINTS.map(|name| table.required(name, &mut errors));
    let alpha_col = table.required("alpha_r_deg", &mut errors);
    let t_s_col = table.col("t_s");

    let mut readings = Vec::new();
    let mut seen: HashMap<(String, String), usize> = HashMap::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let Some(cells) = table.cells(record, &mut errors) else {
            continue;
        };
        let mut row = Row {
            line: record.line,
            cells,
            errors: &mut errors,
            ok: true,
        };
        let pose = row.label(pose_col.as_ref());
        let arm = row.label(arm_col.as_ref());
        let joints = [
            row.angle(joint_cols[0].as_ref(), true),
            row.angle(joint_cols[1].as_ref(), true),
            row.angle(joint_cols[2].as_ref(), true),
        ];
        let alpha_r_deg = row.angle(alpha_col.as_ref(), true);
        let t_s = row.optional_number(t_s_col.as_ref());
        let ok = row.ok;

        let (Some(pose), Some(arm)) = (pose, arm) else {
            continue;
        };
        let key = (pose, arm);
        if let Some(&first) = seen.get(&key) {
            errors.push(
                record.line,
                Some("arm"),
                format!(
                    "pose {:?}, arm {:?} is already on line {first}",
                    key.0, key.1
                ),
            );
            continue;
        }
        seen.insert(key.clone(), record.line);
        if let (true, [Some(phi0), Some(phi1), Some(phi4)], Some(alpha_r_deg)) =
            (ok, joints, alpha_r_deg)
        {
            let (pose, arm) = key;
            readings.push(ObjectPoseReading {
                line: record.line,
                pose,
                arm,
                joints_deg: [phi0, phi1, phi4],
                alpha_r_deg,
                t_s,
            });
        }
    }

    if errors.is_empty() {
        Ok(readings)
    } else {
        Err(errors.finish())
    }
}

// ---------------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------------

/// A column the writer knows how to fill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutCol {
    Arm,
    Pose,
    Cycle,
    Role,
    Joint(usize),
    Position(usize),
    Orientation(usize),
    TS,
    Payload,
    Dir(usize),
    Temp,
    Setup,
    Std(usize),
    Extra(usize),
}

/// Columns to write, in order. A campaign read from a file is written with its own header
/// order (so that `parse(write(c)) == c`); spec columns its rows need but its header lacks
/// are appended in spec order, and a campaign built in code (empty `columns`) gets the spec
/// columns then the extra columns.
fn output_columns(c: &Campaign) -> Vec<(String, OutCol)> {
    let n = c.layout.joint_count();
    let serial = matches!(c.layout, JointLayout::Serial { .. });
    let joint_names = c.layout.joint_names();
    let dir_names = c.layout.dir_names();

    // Every column this campaign could have, in spec order, with whether its rows need it.
    let mut all: Vec<(String, OutCol, bool)> = vec![
        ("arm".into(), OutCol::Arm, true),
        ("pose".into(), OutCol::Pose, true),
        // Without a cycle column every row is cycle 1, so the column is needed only then.
        (
            "cycle".into(),
            OutCol::Cycle,
            c.rows.iter().any(|r| r.cycle != 1),
        ),
        ("role".into(), OutCol::Role, true),
    ];
    for (k, name) in joint_names.into_iter().enumerate() {
        all.push((name, OutCol::Joint(k), true));
    }
    for (axis, name) in POSITION.iter().enumerate() {
        all.push((name.to_string(), OutCol::Position(axis), true));
    }
    if serial {
        let needed = c.rows.iter().any(|r| r.orientation_deg.is_some());
        for (axis, name) in ORIENTATION.iter().enumerate() {
            all.push((name.to_string(), OutCol::Orientation(axis), needed));
        }
    }
    all.push((
        "t_s".into(),
        OutCol::TS,
        c.rows.iter().any(|r| r.t_s.is_some()),
    ));
    let payload = c.rows.iter().any(|r| r.payload_kg.is_some());
    all.push(("payload_kg".into(), OutCol::Payload, payload));
    for (k, name) in dir_names.into_iter().enumerate().take(n) {
        let needed = c
            .rows
            .iter()
            .any(|r| r.dir.get(k).copied().flatten().is_some());
        all.push((name, OutCol::Dir(k), needed));
    }
    all.push((
        "temp_c".into(),
        OutCol::Temp,
        c.rows.iter().any(|r| r.temp_c.is_some()),
    ));
    all.push((
        "setup".into(),
        OutCol::Setup,
        c.rows.iter().any(|r| !r.setup.is_empty()),
    ));
    for (k, name) in STD.iter().enumerate() {
        let needed = c.rows.iter().any(|r| r.std_mm[k].is_some());
        all.push((name.to_string(), OutCol::Std(k), needed));
    }
    for (i, name) in c.extra_columns.iter().enumerate() {
        all.push((name.clone(), OutCol::Extra(i), true));
    }

    let mut out: Vec<(String, OutCol)> = Vec::new();
    for name in &c.columns {
        if out.iter().any(|(n, _)| n == name) {
            continue;
        }
        if let Some((n, col, _)) = all.iter().find(|(n, _, _)| n == name) {
            out.push((n.clone(), *col));
        }
    }
    for (name, col, needed) in all {
        if needed && !out.iter().any(|(_, c)| *c == col) {
            out.push((name, col));
        }
    }
    out
}

fn number_text(v: Option<f64>) -> String {
    // Display of f64 is the shortest text that reads back to the same value.
    v.map(|v| v.to_string()).unwrap_or_default()
}

fn cell(row: &Measurement, col: OutCol) -> String {
    match col {
        OutCol::Arm => row.arm.clone(),
        OutCol::Pose => row.pose.clone(),
        OutCol::Cycle => row.cycle.to_string(),
        OutCol::Role => row.role.as_str().to_string(),
        OutCol::Joint(k) => number_text(row.joints_deg.get(k).copied()),
        OutCol::Position(axis) => number_text(row.position_mm.get(axis).copied()),
        OutCol::Orientation(axis) => {
            number_text(row.orientation_deg.and_then(|o| o.get(axis).copied()))
        }
        OutCol::TS => number_text(row.t_s),
        OutCol::Payload => number_text(row.payload_kg),
        OutCol::Dir(k) => match row.dir.get(k).copied().flatten() {
            None => String::new(),
            Some(d) if d > 0 => "+1".to_string(),
            Some(d) if d < 0 => "-1".to_string(),
            Some(d) => d.to_string(),
        },
        OutCol::Temp => number_text(row.temp_c),
        OutCol::Setup => row.setup.clone(),
        OutCol::Std(k) => number_text(row.std_mm[k]),
        OutCol::Extra(i) => row.extra.get(i).cloned().unwrap_or_default(),
    }
}

/// Appends one CSV record; fields that hold a comma, quote or line break are quoted.
fn write_record<I, S>(out: &mut String, fields: I)
where
    I: IntoIterator<Item = S>,
    S: AsRef<str>,
{
    for (i, field) in fields.into_iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let field = field.as_ref();
        if field.contains([',', '"', '\n', '\r']) {
            out.push('"');
            out.push_str(&field.replace('"', "\"\""));
            out.push('"');
        } else {
            out.push_str(field);
        }
    }
    out.push('\n');
}

/// Writes a campaign as CSV (header, then one line per row). Reading the text back with
/// [`parse_campaign`] gives the same campaign except for the `line` numbers.
pub fn write_campaign(c: &Campaign) -> String {
    let columns = output_columns(c);
    let mut out = String::new();
    write_record(&mut out, columns.iter().map(|(name, _)| name.as_str()));
    for row in &c.rows {
        write_record(&mut out, columns.iter().map(|(_, col)| cell(row, *col)));
    }
    out
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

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
mod tests {
    use super::*;

    const EXAMPLE: &str = "\
arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s
1,P01,1,identification,-40.000000,130.000000,35.000000,226.8093,-187.9482,627.9810,12.0
1,R1,1,reference,0.000000,107.505466,15.881689,503.8688,1.5751,501.8868,3600.0
";

    const HEADER: &str = "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm";

    /// A file with HEADER and the given data lines (header is line 1).
    fn file(rows: &[&str]) -> String {
        let mut text = format!("{HEADER}\n");
        for row in rows {
            text.push_str(row);
            text.push('\n');
        }
        text
    }

    const GOOD: &str = "1,P01,1,identification,-40,130,35,226.8,-187.9,627.9";

    fn errors_of(text: &str) -> Vec<CsvError> {
        match parse_campaign(text) {
            Ok(c) => panic!("expected errors, parsed {c:?}"),
            Err(e) => e,
        }
    }

    /// The error at `line` about `column`; fails the test when there is none.
    fn find<'a>(errors: &'a [CsvError], line: usize, column: Option<&str>) -> &'a CsvError {
        errors
            .iter()
            .find(|e| e.line == line && e.column.as_deref() == column)
            .unwrap_or_else(|| panic!("no error at line {line}, column {column:?}: {errors:#?}"))
    }

    fn single(text: &str, line: usize, column: Option<&str>) -> CsvError {
        let errors = errors_of(text);
        assert_eq!(errors.len(), 1, "{errors:#?}");
        find(&errors, line, column).clone()
    }

    #[test]
    fn data_md_example_parses() {
        let c = parse_campaign(EXAMPLE).expect("example parses");
        assert_eq!(c.layout, JointLayout::Paragrip);
        assert_eq!(c.rows.len(), 2);
        assert!(c.extra_columns.is_empty());
        let r = &c.rows[0];
        assert_eq!(r.line, 2);
        assert_eq!((r.arm.as_str(), r.pose.as_str(), r.cycle), ("1", "P01", 1));
        assert_eq!(r.role, Role::Identification);
        assert_eq!(r.joints_deg, vec![-40.0, 130.0, 35.0]);
        assert_eq!(r.position_mm, [226.8093, -187.9482, 627.9810]);
        assert_eq!(r.t_s, Some(12.0));
        assert_eq!(r.dir, vec![None, None, None]);
        assert_eq!(r.orientation_deg, None);
        assert_eq!(c.rows[1].role, Role::Reference);
        assert_eq!(c.rows[1].line, 3);
        assert_eq!(c.arms(), vec!["1".to_string()]);
        assert_eq!(
            c.joint_column_names(),
            vec!["phi0_deg", "phi1_deg", "phi4_deg"]
        );
    }

    #[test]
    fn bom_crlf_and_quoted_fields_accepted() {
        let text = "\u{feff}arm,\"pose\",role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,note\r\n\
                    \"1\",\"P,01\",identification,1,2,3,10,20,30,\"said \"\"hi\"\"\"\r\n\
                    2, \"P02\" ,reference,1,2,3,10,20,30,\"two\r\nlines\"\r\n\
                    2,P03,reference,1,2,3,10,20,30,x\r\n";
        let c = parse_campaign(text).expect("parses");
        assert_eq!(c.columns[0], "arm");
        assert_eq!(c.rows.len(), 3);
        assert_eq!(c.rows[0].pose, "P,01");
        assert_eq!(c.rows[0].extra, vec!["said \"hi\"".to_string()]);
        assert_eq!(c.rows[1].pose, "P02");
        assert_eq!(c.rows[1].extra, vec!["two\r\nlines".to_string()]);
        // The quoted line break spans lines 3 and 4, so the next row is on line 5.
        assert_eq!(c.rows[2].line, 5);
        assert_eq!(c.rows[0].cycle, 1, "cycle defaults to 1");
    }

    #[test]
    fn extra_columns_kept() {
        let text = "operator,arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,probe\n\
                    ann,1,P01,identification,1,2,3,10,20,30,T1\n";
        let c = parse_campaign(text).expect("parses");
        assert_eq!(c.extra_columns, vec!["operator", "probe"]);
        assert_eq!(c.rows[0].extra, vec!["ann", "T1"]);
    }

    #[test]
    fn round_trip_write_parse() {
        let text = "probe,arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s,\
                    payload_kg,dir_phi0,dir_phi1,dir_phi4,temp_c\n\
                    \"a,b\",1,P01,1,identification,-40.5,130.125,35,226.8093,-187.9482,627.981,\
                    12,0.5,+1,-1,,20.5\n\
                    \"q\"\"x\",2,P01,2,reference,0.1,1e-7,-0,1,2,3,,,1,,-1,\n";
        let c = parse_campaign(text).expect("parses");
        let written = write_campaign(&c);
        let back = parse_campaign(&written).expect("written text parses");
        assert_eq!(back, c, "{written}");

        // A campaign built in code: spec columns first, then extras.
        let mut built = c.clone();
        built.columns.clear();
        let written = write_campaign(&built);
        assert!(
            written.starts_with("arm,pose,cycle,role,phi0_deg,"),
            "{written}"
        );
        assert!(written
            .lines()
            .next()
            .is_some_and(|h| h.ends_with(",probe")));
        let back = parse_campaign(&written).expect("parses");
        assert_eq!(back.rows, c.rows);
    }

    #[test]
    fn serial_robot_with_orientation() {
        let text = "arm,pose,role,q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm,\
                    rx_deg,ry_deg,rz_deg,dir_q2\n\
                    ur5,P1,identification,0,-90,90,-90,-90,0,400,-100,300,180,0,90,-1\n\
                    ur5,P2,reference,10,-80,70,-80,-90,5,380,-90,320,,,,\n";
        let c = parse_campaign(text).expect("parses");
        assert_eq!(c.layout, JointLayout::Serial { joints: 6 });
        assert_eq!(c.joint_column_names()[5], "q6_deg");
        assert_eq!(
            c.rows[0].joints_deg,
            vec![0.0, -90.0, 90.0, -90.0, -90.0, 0.0]
        );
        assert_eq!(c.rows[0].orientation_deg, Some([180.0, 0.0, 90.0]));
        assert_eq!(c.rows[1].orientation_deg, None);
        assert_eq!(c.rows[0].dir, vec![None, Some(-1), None, None, None, None]);
        let back = parse_campaign(&write_campaign(&c)).expect("round trip");
        assert_eq!(back, c);
    }

    #[test]
    fn several_bad_rows_give_several_errors() {
        let text = file(&[
            GOOD,
            "1,P02,1,identification,-40,400,35,226.8,-187.9,627.9",
            "1,P03,1,ident,-40,130,35,226.8,-187.9,627.9",
            "1,P04,0,identification,abc,130,35,226.8,-187.9,627.9",
        ]);
        let errors = errors_of(&text);
        assert_eq!(errors.len(), 4, "{errors:#?}");
        find(&errors, 3, Some("phi1_deg"));
        find(&errors, 4, Some("role"));
        find(&errors, 5, Some("cycle"));
        find(&errors, 5, Some("phi0_deg"));
    }

    #[test]
    fn missing_required_columns_one_error_each() {
        let text = "arm,phi0_deg,phi1_deg,phi4_deg,x_mm,z_mm\n1,1,2,3,4,5\n";
        let errors = errors_of(text);
        assert_eq!(errors.len(), 3, "{errors:#?}");
        for column in ["pose", "role", "y_mm"] {
            let e = find(&errors, 1, Some(column));
            assert_eq!(e.message, "missing required column");
        }
    }

    #[test]
    fn header_names_matched_exactly_with_hint() {
        let text = "ARM,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                    1,P,reference,1,2,3,4,5,6\n";
        let e = single(text, 1, Some("arm"));
        assert!(e.message.contains("lower case"), "{}", e.message);
        // Surrounding whitespace of header cells is trimmed.
        let text = " arm , pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                    1,P,reference,1,2,3,4,5,6\n";
        assert!(parse_campaign(text).is_ok());
    }

    #[test]
    fn duplicate_header_name() {
        let text = format!("{HEADER},x_mm\n{GOOD},1\n");
        let e = single(&text, 1, Some("x_mm"));
        assert!(e.message.contains("duplicate"), "{}", e.message);
    }

    #[test]
    fn empty_header_name() {
        let text = format!("{HEADER},\n{GOOD},\n");
        let e = single(&text, 1, None);
        assert!(e.message.contains("column 11"), "{}", e.message);
    }

    #[test]
    fn paragrip_needs_all_three_joints() {
        let text = "arm,pose,role,phi0_deg,x_mm,y_mm,z_mm\n1,P,reference,1,4,5,6\n";
        let errors = errors_of(text);
        assert_eq!(errors.len(), 2, "{errors:#?}");
        find(&errors, 1, Some("phi1_deg"));
        find(&errors, 1, Some("phi4_deg"));
    }

    #[test]
    fn serial_needs_every_joint_up_to_the_highest() {
        let text = "arm,pose,role,q1_deg,q2_deg,q4_deg,x_mm,y_mm,z_mm\n\
                    1,P,reference,1,2,4,4,5,6\n";
        let e = single(text, 1, Some("q3_deg"));
        assert_eq!(e.message, "missing required column");
    }

    #[test]
    fn no_joint_columns_names_the_phi_columns() {
        let text = "arm,pose,role,x_mm,y_mm,z_mm\n1,P,reference,4,5,6\n";
        let errors = errors_of(text);
        assert_eq!(errors.len(), 3, "{errors:#?}");
        for column in PARAGRIP_JOINTS {
            find(&errors, 1, Some(column));
        }
    }

    #[test]
    fn both_joint_kinds_rejected() {
        let text = format!("{HEADER},q1_deg\n{GOOD},5\n");
        let e = single(&text, 1, Some("q1_deg"));
        assert!(e.message.contains("both"), "{}", e.message);
    }

    #[test]
    fn badly_numbered_joint_column() {
        let text = "arm,pose,role,q0_deg,q1_deg,x_mm,y_mm,z_mm\n1,P,reference,1,2,4,5,6\n";
        single(text, 1, Some("q0_deg"));
        let text = "arm,pose,role,q01_deg,q1_deg,x_mm,y_mm,z_mm\n1,P,reference,1,2,4,5,6\n";
        single(text, 1, Some("q01_deg"));
        let text = "arm,pose,role,q1_deg,q99999999999999999999999_deg,x_mm,y_mm,z_mm\n\
                    1,P,reference,1,2,4,5,6\n";
        single(text, 1, Some("q99999999999999999999999_deg"));
    }

    #[test]
    fn columns_of_the_other_kind_rejected() {
        let text = format!("{HEADER},rx_deg,dir_q1\n{GOOD},1,1\n");
        let errors = errors_of(&text);
        assert_eq!(errors.len(), 2, "{errors:#?}");
        find(&errors, 1, Some("rx_deg"));
        find(&errors, 1, Some("dir_q1"));

        let text = "arm,pose,role,q1_deg,q2_deg,x_mm,y_mm,z_mm,dir_phi0,dir_q3\n\
                    1,P,reference,1,2,4,5,6,1,1\n";
        let errors = errors_of(text);
        assert_eq!(errors.len(), 2, "{errors:#?}");
        find(&errors, 1, Some("dir_phi0"));
        find(&errors, 1, Some("dir_q3"));
    }

    #[test]
    fn orientation_all_three_or_none() {
        let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg\n\
                    1,P,reference,1,4,5,6,1,2\n";
        single(text, 1, Some("rz_deg"));
        let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\n\
                    1,P,reference,1,4,5,6,1,,3\n";
        single(text, 2, Some("ry_deg"));
        let text = "arm,pose,role,q1_deg,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\n\
                    1,P,reference,1,4,5,6,1,2,361\n";
        single(text, 2, Some("rz_deg"));
    }

    #[test]
    fn numbers_must_be_finite() {
        for bad in ["NaN", "inf", "-infinity", "abc", "1.2.3", "1,5", ""] {
            let row = format!("1,P01,1,identification,-40,130,35,\"{bad}\",-187.9,627.9");
            let e = single(&file(&[&row]), 2, Some("x_mm"));
            assert!(!e.message.is_empty());
        }
        let row = "1,P01,1,identification,-40,130,35,\"1,5\",-187.9,627.9";
        let e = single(&file(&[row]), 2, Some("x_mm"));
        assert!(e.message.contains("decimal separator"), "{}", e.message);
        let row = "1,P01,1,identification,-40,,35,1,2,3";
        let e = single(&file(&[row]), 2, Some("phi1_deg"));
        assert!(e.message.contains("required"), "{}", e.message);
    }

    #[test]
    fn angles_within_one_turn() {
        let row = "1,P01,1,identification,-40,400,35,226.8,-187.9,627.9";
        let e = single(&file(&[row]), 2, Some("phi1_deg"));
        assert_eq!(
            e.to_string(),
            "line 2, column phi1_deg: angle 400 outside [-360, 360]"
        );
        let row = "1,P01,1,identification,-360.0001,360,-360,226.8,-187.9,627.9";
        single(&file(&[row]), 2, Some("phi0_deg"));
    }

    #[test]
    fn positions_within_5_m() {
        let row = "1,P01,1,identification,-40,130,35,10,6000,1";
        let e = single(&file(&[row]), 2, Some("y_mm"));
        assert!(e.message.contains("y_mm"), "{}", e.message);
        // Each axis within 5 m, the norm beyond: reported on x_mm.
        let row = "1,P01,1,identification,-40,130,35,3000,3000,3000";
        let e = single(&file(&[row]), 2, Some("x_mm"));
        assert!(e.message.contains("5196.2"), "{}", e.message);
        // Exactly 5 m is accepted.
        let row = "1,P01,1,identification,-40,130,35,3000,4000,0";
        assert!(parse_campaign(&file(&[row])).is_ok());
    }

    #[test]
    fn cycle_positive_integer() {
        for bad in ["0", "-1", "1.5", "x", "99999999999"] {
            let row = format!("1,P01,{bad},identification,-40,130,35,226.8,-187.9,627.9");
            single(&file(&[&row]), 2, Some("cycle"));
        }
        let row = "1,P01,,identification,-40,130,35,226.8,-187.9,627.9";
        let c = parse_campaign(&file(&[row])).expect("empty cycle is the default");
        assert_eq!(c.rows[0].cycle, 1);
    }

    #[test]
    fn role_from_its_set() {
        let row = "1,P01,1,Reference,-40,130,35,226.8,-187.9,627.9";
        let e = single(&file(&[row]), 2, Some("role"));
        assert!(e.message.contains("Reference"), "{}", e.message);
        let row = "1,P01,1,,-40,130,35,226.8,-187.9,627.9";
        single(&file(&[row]), 2, Some("role"));
    }

    #[test]
    fn dir_from_its_set() {
        let header = format!("{HEADER},dir_phi0,dir_phi1,dir_phi4");
        let text = format!("{header}\n{GOOD},+1,-1,\n1,P02,1,reference,1,2,3,4,5,6,1,,-1\n");
        let c = parse_campaign(&text).expect("parses");
        assert_eq!(c.rows[0].dir, vec![Some(1), Some(-1), None]);
        assert_eq!(c.rows[1].dir, vec![Some(1), None, Some(-1)]);
        let text = format!("{header}\n{GOOD},0,-1,\n");
        single(&text, 2, Some("dir_phi0"));
        let text = format!("{header}\n{GOOD},1,2,\n");
        single(&text, 2, Some("dir_phi1"));
    }

    #[test]
    fn payload_not_negative() {
        let text = format!("{HEADER},payload_kg\n{GOOD},-0.5\n");
        let e = single(&text, 2, Some("payload_kg"));
        assert!(e.message.contains("negative"), "{}", e.message);
        let text = format!("{HEADER},payload_kg\n{GOOD},inf\n");
        single(&text, 2, Some("payload_kg"));
        let text = format!("{HEADER},payload_kg\n{GOOD},0\n");
        assert_eq!(
            parse_campaign(&text).map(|c| c.rows[0].payload_kg),
            Ok(Some(0.0))
        );
    }

    #[test]
    fn t_s_and_temp_c_finite() {
        let text = format!("{HEADER},t_s,temp_c\n{GOOD},nan,20\n");
        single(&text, 2, Some("t_s"));
        let text = format!("{HEADER},t_s,temp_c\n{GOOD},1,-inf\n");
        single(&text, 2, Some("temp_c"));
        let text = format!("{HEADER},t_s,temp_c\n{GOOD},,\n");
        let c = parse_campaign(&text).expect("empty optional cells");
        assert_eq!((c.rows[0].t_s, c.rows[0].temp_c), (None, None));
    }

    #[test]
    fn duplicate_arm_pose_cycle() {
        let text = file(&[
            GOOD,
            "1,P01,2,identification,-40,130,35,226.8,-187.9,627.9",
            "2,P01,1,identification,-40,130,35,226.8,-187.9,627.9",
            "1,P01,1,reference,-40,130,35,226.8,-187.9,627.9",
        ]);
        let e = single(&text, 5, Some("pose"));
        assert!(e.message.contains("line 2"), "{}", e.message);
        // Without a cycle column every row is cycle 1.
        let text = "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
                    1,P,reference,1,2,3,4,5,6\n\
                    1,P,reference,1,2,3,4,5,6\n";
        single(text, 3, Some("pose"));
    }

    #[test]
    fn empty_file() {
        for text in ["", "  \n\t\r\n", "\u{feff}"] {
            let errors = errors_of(text);
            assert_eq!(
                errors,
                vec![CsvError {
                    line: 0,
                    column: None,
                    message: "empty file".into()
                }]
            );
            assert_eq!(errors[0].to_string(), "empty file");
        }
    }

    #[test]
    fn header_alone() {
        let e = single(&format!("{HEADER}\n\n"), 1, None);
        assert_eq!(e.message, "no data rows");
        let e = single(HEADER, 1, None);
        assert_eq!(e.message, "no data rows");
    }

    #[test]
    fn wrong_delimiter() {
        let text = HEADER.replace(',', ";") + "\n1;P01;1;reference;1;2;3;4;5;6\n";
        let e = single(&text, 1, None);
        assert!(
            e.message.contains("comma") && e.message.contains("';'"),
            "{}",
            e.message
        );
        let text = HEADER.replace(',', "\t") + "\n1\tP01\t1\treference\t1\t2\t3\t4\t5\t6\n";
        let e = single(&text, 1, None);
        assert!(
            e.message.contains("comma") && e.message.contains("tab"),
            "{}",
            e.message
        );
    }

    #[test]
    fn field_count_must_match_header() {
        let text = file(&[GOOD, "1,P02,1,identification,-40,130,35,226.8,-187.9", GOOD]);
        let errors = errors_of(&text);
        assert_eq!(errors.len(), 2, "{errors:#?}");
        let e = find(&errors, 3, None);
        assert!(e.message.contains("9 fields"), "{}", e.message);
        find(&errors, 4, Some("pose")); // GOOD twice: duplicate
        let text = file(&[&format!("{GOOD},extra")]);
        single(&text, 2, None);
    }

    #[test]
    fn blank_lines_skipped_but_counted() {
        let text = format!("\n{HEADER}\n\n   \n{GOOD}\r\n\t\n1,P02,1,reference,1,2,3,4,5,6\n\n");
        let c = parse_campaign(&text).expect("parses");
        let lines: Vec<usize> = c.rows.iter().map(|r| r.line).collect();
        assert_eq!(lines, vec![5, 7]);
        let text = format!("{HEADER}\n\n\n1,P02,1,reference,1,2,3,4,5,6000\n");
        single(&text, 4, Some("z_mm"));
    }

    #[test]
    fn unterminated_quote() {
        let text = file(&[
            GOOD,
            "1,\"P02,1,identification,-40,130,35,226.8,-187.9,627.9",
            GOOD,
        ]);
        let e = single(&text, 3, Some("pose"));
        assert!(e.message.contains("unterminated"), "{}", e.message);
        let text = "arm,\"pose,role\n";
        let e = single(text, 1, None);
        assert!(e.message.contains("unterminated"), "{}", e.message);
    }

    #[test]
    fn text_after_closing_quote() {
        let row = "1,\"P01\"x,1,identification,-40,130,35,226.8,-187.9,627.9";
        let e = single(&file(&[row]), 2, Some("pose"));
        assert!(e.message.contains("closing quote"), "{}", e.message);
    }

    #[test]
    fn arm_and_pose_not_empty() {
        let row = ",P01,1,identification,-40,130,35,226.8,-187.9,627.9";
        single(&file(&[row]), 2, Some("arm"));
        let row = "1,  ,1,identification,-40,130,35,226.8,-187.9,627.9";
        single(&file(&[row]), 2, Some("pose"));
    }

    #[test]
    fn error_list_capped() {
        let rows: Vec<String> = (0..1500)
            .map(|i| format!("1,P{i},1,identification,999,130,35,1,2,3"))
            .collect();
        let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
        let errors = errors_of(&file(&refs));
        assert_eq!(errors.len(), MAX_ERRORS);
        find(&errors, 2, Some("phi0_deg"));
        let last = errors.last().map(|e| e.message.clone()).unwrap_or_default();
        assert!(last.contains("more than"), "{last}");
    }

    #[test]
    fn display_format() {
        let e = CsvError {
            line: 7,
            column: Some("phi1_deg".into()),
            message: "angle 400 outside [-360, 360]".into(),
        };
        assert_eq!(
            e.to_string(),
            "line 7, column phi1_deg: angle 400 outside [-360, 360]"
        );
        let e = CsvError {
            line: 3,
            column: None,
            message: "row has 9 fields but the header has 10".into(),
        };
        assert_eq!(
            e.to_string(),
            "line 3: row has 9 fields but the header has 10"
        );
    }

    #[test]
    fn odd_input_does_not_panic() {
        let long = "é".repeat(100);
        let inputs = [
            "\"".to_string(),
            "\"\"\"".to_string(),
            ",,,\n,,,".to_string(),
            "\r".to_string(),
            "\r\r\n\r".to_string(),
            format!("{HEADER}\n{long},P,1,reference,1,2,3,4,5,{long}\n"),
            format!("{HEADER}\n\"{long}"),
            "日本,語\n1,2\n".to_string(),
            "q1_deg\n1\n".to_string(),
            "\u{feff}\u{feff}arm\n".to_string(),
        ];
        for text in &inputs {
            let _ = parse_campaign(text);
            let _ = parse_selfcal(text);
        }
        let text = format!("{HEADER}\n1,P,1,reference,1,2,3,4,5,{long}\n");
        let e = single(&text, 2, Some("z_mm"));
        assert!(e.message.contains("..."), "{}", e.message);
    }

    const SELFCAL: &str = "pose,arm,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg,t_s\n\
                           O1,1,-40,130,35,10.5,1\n\
                           O1,2,40,120,30,-10,\n\
                           O2,1,0,100,20,0,5\n";

    #[test]
    fn selfcal_parses() {
        let readings = parse_selfcal(SELFCAL).expect("parses");
        assert_eq!(readings.len(), 3);
        assert_eq!(
            readings[0],
            ObjectPoseReading {
                line: 2,
                pose: "O1".into(),
                arm: "1".into(),
                joints_deg: [-40.0, 130.0, 35.0],
                alpha_r_deg: 10.5,
                t_s: Some(1.0),
            }
        );
        assert_eq!(readings[1].t_s, None);
        let no_t = "arm,pose,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg\n1,O1,1,2,3,4\n";
        assert_eq!(parse_selfcal(no_t).map(|r| r.len()), Ok(1));
    }

    fn selfcal_errors(text: &str) -> Vec<CsvError> {
        match parse_selfcal(text) {
            Ok(r) => panic!("expected errors, parsed {r:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn selfcal_missing_columns() {
        let errors = selfcal_errors("pose,arm,phi0_deg,phi4_deg\nO1,1,1,2\n");
        assert_eq!(errors.len(), 2, "{errors:#?}");
        find(&errors, 1, Some("phi1_deg"));
        find(&errors, 1, Some("alpha_r_deg"));
    }

    #[test]
    fn selfcal_duplicate_pose_arm() {
        let text = format!("{SELFCAL}O1,2,1,2,3,4,5\n");
        let errors = selfcal_errors(&text);
        assert_eq!(errors.len(), 1, "{errors:#?}");
        let e = find(&errors, 5, Some("arm"));
        assert!(e.message.contains("line 3"), "{}", e.message);
    }

    #[test]
    fn selfcal_values_checked() {
        let text = format!("{SELFCAL}O3,1,1,2,3,361,x\nO4,,1,2,3,4,\n");
        let errors = selfcal_errors(&text);
        assert_eq!(errors.len(), 3, "{errors:#?}");
        find(&errors, 5, Some("alpha_r_deg"));
        find(&errors, 5, Some("t_s"));
        find(&errors, 6, Some("arm"));
        let errors = selfcal_errors("");
        find(&errors, 0, None);
        let errors = selfcal_errors("pose;arm\n");
        find(&errors, 1, None);
    }
}
