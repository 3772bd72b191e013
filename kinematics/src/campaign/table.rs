//! The header of a campaign file: its columns checked, classified, and planned into the
//! campaign's layout (PARAGRIP or serial joints, optional columns, metadata).

use super::*;

// ---------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------

/// A column of the header: its name and position.
#[derive(Debug, Clone)]
pub(super) struct Col {
    pub(super) name: String,
    pub(super) index: usize,
}

/// The file split into a checked header and the data records.
pub(super) struct Table {
    pub(super) header_line: usize,
    pub(super) names: Vec<String>,
    /// Name -> position of its first occurrence (empty names are left out).
    pub(super) index: HashMap<String, usize>,
    pub(super) rows: Vec<Record>,
}

impl Table {
    pub(super) fn col(&self, name: &str) -> Option<Col> {
        self.index.get(name).map(|&index| Col {
            name: name.to_string(),
            index,
        })
    }

    /// A required column, or an error on the header line naming it.
    pub(super) fn required(&self, name: &str, errors: &mut Errors) -> Option<Col> {
        let col = self.col(name);
        if col.is_none() {
            errors.push(self.header_line, Some(name), self.missing_message(name));
        }
        col
    }

    /// "missing required column", with a hint when the name is there in other case.
    pub(super) fn missing_message(&self, name: &str) -> String {
        match self.names.iter().find(|n| n.to_lowercase() == name) {
            Some(found) => format!(
                "missing required column (found {:?}; column names are lower case)",
                shown(found)
            ),
            None => "missing required column".to_string(),
        }
    }

    /// The fields of a data record, or None after reporting why the record is unusable.
    pub(super) fn cells<'r>(&self, record: &'r Record, errors: &mut Errors) -> Option<&'r [Field]> {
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
pub(super) fn read_table(text: &str, errors: &mut Errors) -> Option<Table> {
    let TableStart {
        line,
        names,
        index,
        records,
    } = table_start(text, errors)?;
    let rows: Vec<Record> = records.collect();
    if rows.is_empty() {
        errors.push(line, None, "no data rows");
    }
    Some(Table {
        header_line: line,
        names,
        index,
        rows,
    })
}

/// The number in `q12_deg` (prefix "q", suffix "_deg") or `dir_q3` (prefix "dir_q").
/// None: not a joint name at all (kept as an extra column). Some(Err): looks like one but
/// the index is not 1..=MAX_SERIAL_JOINTS written plainly.
pub(super) fn joint_index(name: &str, prefix: &str, suffix: &str) -> Option<Result<usize, String>> {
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
pub(super) enum Kind {
    Common,
    ParagripJoint,
    ParagripDir,
    Orientation,
    SerialJoint(usize),
    SerialDir(usize),
    BadJoint(String),
    Extra,
}

pub(super) fn classify(name: &str) -> Kind {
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
pub(super) struct CampaignPlan {
    pub(super) layout: Option<JointLayout>,
    pub(super) arm: Option<Col>,
    pub(super) pose: Option<Col>,
    pub(super) cycle: Option<Col>,
    pub(super) role: Option<Col>,
    pub(super) joints: Vec<Option<Col>>,
    pub(super) position: [Option<Col>; 3],
    /// Some when the file has orientation columns (serial robots only).
    pub(super) orientation: Option<[Option<Col>; 3]>,
    pub(super) t_s: Option<Col>,
    pub(super) payload_kg: Option<Col>,
    pub(super) temp_c: Option<Col>,
    pub(super) setup: Option<Col>,
    pub(super) std: [Option<Col>; 3],
    pub(super) dirs: Vec<Option<Col>>,
    pub(super) extras: Vec<Col>,
}

pub(super) fn plan_campaign(table: &Table, errors: &mut Errors) -> CampaignPlan {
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
    // One axis' uncertainty alone would be dropped without a word: a row's uncertainty is
    // its three axes'.
    let std = STD.map(|name| table.col(name));
    if std.iter().any(Option::is_some) {
        for (col, name) in std.iter().zip(STD) {
            if col.is_none() {
                errors.push(
                    line,
                    Some(name),
                    "missing column: the uncertainty needs sx_mm, sy_mm and sz_mm together",
                );
            }
        }
    }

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
        std,
        dirs,
        extras,
    }
}
