//! The campaign writer: the columns the reader takes, in the spec's order, numbers that
//! read back to the same value.

use super::*;

// ---------------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------------

/// A column the writer knows how to fill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum OutCol {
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
pub(super) fn output_columns(c: &Campaign) -> Vec<(String, OutCol)> {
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

pub(super) fn number_text(v: Option<f64>) -> String {
    // Display of f64 is the shortest text that reads back to the same value.
    v.map(|v| v.to_string()).unwrap_or_default()
}

pub(super) fn cell(row: &Measurement, col: OutCol) -> String {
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
pub(super) fn write_record<I, S>(out: &mut String, fields: I)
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
