//! Importers for the public laser-tracker campaigns of serial robots (`shared/data/`): pure
//! functions from the file's text to the project's [`Campaign`] (serial layout, every row an
//! identification pose), so the CLI writes it with [`crate::campaign::write_campaign`] and
//! the browser can preview the same conversion.
//!
//! Every malformed row is reported with its line (and column), and nothing of a file with a
//! problem is returned, as for the campaign reader.
//!
//! # Jacobi (UR5, WAM): `grid.csv`
//! Columns `step_order, x_t, y_t, z_t, x_dif, y_dif, z_dif, joint_1..joint_N` (mm, deg).
//! The targets are the nominal forward kinematics of the commanded joints in the robot base
//! frame with the SMR as tool: registering them against the built-in tables leaves 0.01 mm
//! RMS (UR5) and 0.0005 mm (WAM), so the files are already in the base frame and no
//! registration is needed. The measured position is `target - dif` by default: the source
//! defines the difference as target minus actual (its README: `P_target - P_actual`).
//! The data cannot decide the sign by themselves: to first order a geometric fit explains
//! `+dif` and `-dif` equally (0.1112 mm RMS either way on the UR5), and a gravity-compliance
//! term comes out with mixed signs for both; [`DifSign::MeasuredMinusTarget`] is there for a
//! file that means the other.
//!
//! # Landgraf (UR10): `measurements_*.csv`
//! `;` separated with decimal commas; joints in rad; the T-Mac position in the tracker frame
//! (mm); temperature; a `YYYYMMDDhhmmss` timestamp. The campaign carries positions in the
//! robot base frame, so the importer registers tracker to base by a least-squares rigid fit
//! (Kabsch) of the measured positions to the nominal forward kinematics of the recorded
//! joints (the model's nominal table and tool). That fit takes out the six rigid degrees of
//! freedom that no calibration of the robot could see anyway, and nothing else, so the
//! uncalibrated error after it is the robot's own: what a lab reports after a best-fit
//! registration. The base frame parameters stay free in the identification, so the fit does
//! not need to be perfect. (Keeping the tracker frame and letting the base parameters absorb
//! it would make the "uncalibrated" error metres and the nominal start far from the
//! solution.) Series B and C store the timestamp as `2,02011E+13` (rounded by a spreadsheet),
//! which holds no time: those files get no `t_s`, and the importer says so.

use nalgebra::{Matrix3, Vector3};

use crate::campaign::{shown, Campaign, CsvError, Errors, JointLayout, Measurement, Role};
use crate::model::{Model, Observation};

/// How the `dif` columns of a Jacobi file relate the measured to the target position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DifSign {
    /// `dif = target - measured` (the source's definition; the default).
    TargetMinusMeasured,
    /// `dif = measured - target`.
    MeasuredMinusTarget,
}

impl DifSign {
    /// By the names the CLI (`--dif`) and the upload (`?dif=`) take.
    pub fn from_name(name: &str) -> Result<DifSign, String> {
        match name {
            "target-minus-measured" => Ok(DifSign::TargetMinusMeasured),
            "measured-minus-target" => Ok(DifSign::MeasuredMinusTarget),
            other => Err(format!(
                "'{other}' is not one of target-minus-measured, measured-minus-target"
            )),
        }
    }
}

/// The public formats and the robots each can hold (the first is the default).
pub const FORMATS: &[(&str, &[&str])] =
    &[("jacobi", &["ur5", "wam"]), ("landgraf", &["ur10", "ur5"])];

/// The built-in robot a file of `format` is read with: `robot`, or the format's default.
pub fn robot_for(format: &str, robot: Option<&str>) -> Result<crate::mdh::MdhModel, String> {
    let Some((_, robots)) = FORMATS.iter().find(|(f, _)| *f == format) else {
        return Err(format!(
            "'{format}' is not one of {}",
            FORMATS
                .iter()
                .map(|(f, _)| *f)
                .collect::<Vec<_>>()
                .join(", ")
        ));
    };
    let name = robot.unwrap_or(robots[0]);
    if !robots.contains(&name) {
        return Err(format!(
            "robot '{name}': a {format} file holds {}",
            robots.join(" or ")
        ));
    }
    crate::mdh::builtin(name).ok_or_else(|| format!("unknown robot '{name}'"))
}

/// A converted file and what the conversion found (registration, uncalibrated error).
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    pub campaign: Campaign,
    /// One line each, for the user (the CLI prints them on standard error).
    pub notes: Vec<String>,
    /// Mean and max distance (mm) between the measured position and the nominal model's,
    /// over all rows: the uncalibrated error.
    pub uncalibrated_mean_mm: f64,
    pub uncalibrated_max_mm: f64,
    /// Tracker to base registration (Landgraf only).
    pub registration: Option<Registration>,
}

/// A rigid transform `x_base = rotation * x_tracker + translation_mm`.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    pub rotation: Matrix3<f64>,
    pub translation_mm: Vector3<f64>,
}

/// The records of a file (BOM removed) as (line, fields), read by the crate's one CSV reader
/// ([`crate::records`]) with `delimiter`. A problem of the reader (an unterminated quote)
/// goes into `errors` and drops its record; one in the header ends the reading (None).
fn records(text: &str, delimiter: char, errors: &mut Errors) -> Option<Vec<(usize, Vec<String>)>> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    for (k, r) in crate::records::read_records(text, delimiter)
        .into_iter()
        .enumerate()
    {
        match r.error {
            Some(e) if k == 0 => {
                errors.push(e.line, None, format!("header: {}", e.message));
                return None;
            }
            Some(e) => errors.push(e.line, None, e.message),
            None => out.push((r.line, r.fields.into_iter().map(|f| f.text).collect())),
        }
    }
    Some(out)
}

fn number(cell: &str, decimal_comma: bool) -> Option<f64> {
    let t = cell.trim();
    let v = if decimal_comma {
        t.replace(',', ".").parse::<f64>().ok()?
    } else {
        t.parse::<f64>().ok()?
    };
    v.is_finite().then_some(v)
}

fn find(header: &[&str], name: &str) -> Option<usize> {
    header.iter().position(|h| h.trim() == name)
}

fn stats(errors: &[f64]) -> (f64, f64) {
    if errors.is_empty() {
        return (0.0, 0.0);
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    (mean, errors.iter().cloned().fold(0.0, f64::max))
}

fn nominal_mm(model: &dyn Model, joints_deg: &[f64]) -> Vector3<f64> {
    let p = vec![0.0; model.parameters().len()];
    let obs = Observation::from_joints(joints_deg.iter().map(|d| d.to_radians()).collect());
    model.position(&p, &obs) * 1e3
}

fn row(line: usize, pose: String, joints_deg: Vec<f64>, position: Vector3<f64>) -> Measurement {
    let n = joints_deg.len();
    Measurement {
        line,
        arm: "1".into(),
        pose,
        cycle: 1,
        role: Role::Identification,
        joints_deg,
        position_mm: [position.x, position.y, position.z],
        orientation_deg: None,
        t_s: None,
        payload_kg: None,
        dir: vec![None; n],
        temp_c: None,
        setup: String::new(),
        std_mm: [None; 3],
        extra: vec![],
    }
}

fn spec_columns(n: usize, more: &[&str]) -> Vec<String> {
    let mut c: Vec<String> = ["arm", "pose", "role"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    c.extend((1..=n).map(|k| format!("q{k}_deg")));
    c.extend(["x_mm", "y_mm", "z_mm"].iter().map(|s| s.to_string()));
    c.extend(more.iter().map(|s| s.to_string()));
    c
}

/// Checks the campaign spec's limits on a converted row (angles within one turn, positions
/// within 5 m), so that the written file reads back.
fn check_limits(errors: &mut Errors, line: usize, joints_deg: &[f64], names: &[String], p: f64) {
    for (q, name) in joints_deg.iter().zip(names) {
        if q.abs() > 360.0 {
            errors.push(
                line,
                Some(name),
                format!("joint angle {q} deg outside [-360, 360]"),
            );
        }
    }
    if p > 5000.0 {
        errors.push(
            line,
            None,
            format!("position {p:.1} mm from the origin: more than 5 m"),
        );
    }
}

/// Converts a Jacobi `grid.csv` for `model` (whose joint count must match the file's).
pub fn jacobi(text: &str, model: &dyn Model, sign: DifSign) -> Result<Imported, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(all) = records(text, ',', &mut errors) else {
        return Err(errors.finish());
    };
    let Some((header_line, header)) = all.first() else {
        return Err(vec![CsvError {
            line: 0,
            column: None,
            message: "empty file".into(),
        }]);
    };
    let header_line = *header_line;
    let header: Vec<&str> = header.iter().map(|h| h.trim()).collect();
    let n = model.joint_names().len();
    let mut cols = Vec::new();
    let mut names: Vec<String> = ["step_order", "x_t", "y_t", "z_t", "x_dif", "y_dif", "z_dif"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    names.extend((1..=n).map(|k| format!("joint_{k}")));
    for name in &names {
        match find(&header, name) {
            Some(i) => cols.push(i),
            None => errors.push(header_line, Some(name), "required column missing"),
        }
    }
    if find(&header, &format!("joint_{}", n + 1)).is_some() {
        errors.push(
            header_line,
            Some(&format!("joint_{}", n + 1)),
            format!(
                "the file has more joints than the {} model ({n})",
                model.name()
            ),
        );
    }
    if !errors.is_empty() {
        return Err(errors.finish());
    }
    let mut rows = Vec::new();
    let mut seen = std::collections::HashMap::new();
    let mut unc = Vec::new();
    let mut target_fit = Vec::new();
    let mut difs = Vec::new();
    for (line, cells) in &all[1..] {
        let line = *line;
        let cells: Vec<&str> = cells.iter().map(String::as_str).collect();
        if cells.len() != header.len() {
            errors.push(
                line,
                None,
                format!("{} fields, the header has {}", cells.len(), header.len()),
            );
            continue;
        }
        let mut v = Vec::with_capacity(names.len());
        let mut ok = true;
        for (name, &c) in names.iter().zip(&cols) {
            match number(cells[c], false) {
                Some(x) => v.push(x),
                None => {
                    errors.push(
                        line,
                        Some(name),
                        format!("'{}' is not a finite number", shown(cells[c])),
                    );
                    ok = false;
                }
            }
        }
        if !ok {
            continue;
        }
        let pose = cells[cols[0]].trim().to_string();
        if let Some(first) = seen.insert(pose.clone(), line) {
            errors.push(
                line,
                Some("step_order"),
                format!("step {pose} already on line {first}"),
            );
            continue;
        }
        let target = Vector3::new(v[1], v[2], v[3]);
        let dif = Vector3::new(v[4], v[5], v[6]);
        let measured = match sign {
            DifSign::TargetMinusMeasured => target - dif,
            DifSign::MeasuredMinusTarget => target + dif,
        };
        let joints = v[7..].to_vec();
        check_limits(&mut errors, line, &joints, &names[7..], measured.norm());
        let nominal = nominal_mm(model, &joints);
        unc.push((measured - nominal).norm());
        target_fit.push((target - nominal).norm());
        difs.push(dif.norm());
        let mut m = row(line, pose, joints, measured);
        m.extra = [target.x, target.y, target.z]
            .iter()
            .map(|x| x.to_string())
            .collect();
        rows.push(m);
    }
    if rows.is_empty() && errors.is_empty() {
        errors.push(header_line, None, "no data rows");
    }
    if !errors.is_empty() {
        return Err(errors.finish());
    }
    let (mean, max) = stats(&unc);
    let (tmean, tmax) = stats(&target_fit);
    let (dmean, _) = stats(&difs);
    let notes = vec![
        format!(
            "{} poses; targets vs nominal {} forward kinematics: mean {tmean:.4} mm, max \
             {tmax:.4} mm (the file is in the robot base frame)",
            rows.len(),
            model.name()
        ),
        format!(
            "measured = target {} dif; mean |dif| {dmean:.4} mm; uncalibrated error (measured \
             vs nominal model): mean {mean:.4} mm, max {max:.4} mm",
            if sign == DifSign::TargetMinusMeasured {
                "-"
            } else {
                "+"
            }
        ),
    ];
    Ok(Imported {
        campaign: Campaign {
            layout: JointLayout::Serial { joints: n },
            columns: spec_columns(n, &["x_target_mm", "y_target_mm", "z_target_mm"]),
            extra_columns: vec![
                "x_target_mm".into(),
                "y_target_mm".into(),
                "z_target_mm".into(),
            ],
            rows,
        },
        notes,
        uncalibrated_mean_mm: mean,
        uncalibrated_max_mm: max,
        registration: None,
    })
}

/// Least-squares rigid transform taking `from` onto `to` ([`crate::rigid::fit`]):
/// `to ~ R from + t`. None for fewer than three points or a degenerate (collinear) set.
pub fn rigid_fit(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Option<Registration> {
    let f = crate::rigid::fit(from, to, crate::rigid::Handedness::Rotation)?;
    Some(Registration {
        rotation: f.rotation,
        translation_mm: f.translation,
    })
}

/// UR joint names of the Landgraf files, in chain order.
const LANDGRAF_JOINTS: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// Columns kept as metadata, with the names they get in the campaign (units in the name).
const LANDGRAF_EXTRAS: [(&str, &str); 18] = [
    ("Goal x", "goal_x_m"),
    ("Goal y", "goal_y_m"),
    ("Goal z", "goal_z_m"),
    ("Goal roll", "goal_roll_rad"),
    ("Goal pitch", "goal_pitch_rad"),
    ("Goal yaw", "goal_yaw_rad"),
    ("measurement_x", "tracker_x_mm"),
    ("measurement_y", "tracker_y_mm"),
    ("measurement_z", "tracker_z_mm"),
    ("measurement_rx", "tracker_rx_deg"),
    ("measurement_ry", "tracker_ry_deg"),
    ("measurement_rz", "tracker_rz_deg"),
    ("measurement_std_x", "tracker_std_x_mm"),
    ("measurement_std_y", "tracker_std_y_mm"),
    ("measurement_std_z", "tracker_std_z_mm"),
    ("measurement_std_rx", "tracker_std_rx_deg"),
    ("measurement_std_ry", "tracker_std_ry_deg"),
    ("measurement_std_rz", "tracker_std_rz_deg"),
];

/// Seconds since 1970-01-01 of a `YYYYMMDDhhmmss` stamp; None when it is not one.
fn stamp_seconds(cell: &str) -> Option<f64> {
    let t = cell.trim();
    if t.len() != 14 || !t.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let f = |a: usize, b: usize| t[a..b].parse::<i64>().ok();
    let (y, mo, d, h, mi, s) = (
        f(0, 4)?,
        f(4, 6)?,
        f(6, 8)?,
        f(8, 10)?,
        f(10, 12)?,
        f(12, 14)?,
    );
    if !(1..=12).contains(&mo) || !(1..=31).contains(&d) || h > 23 || mi > 59 || s > 60 {
        return None;
    }
    // Days from the civil date (H. Hinnant's algorithm), valid for the proleptic Gregorian
    // calendar.
    let y2 = if mo <= 2 { y - 1 } else { y };
    let era = y2.div_euclid(400);
    let yoe = y2 - era * 400;
    let mp = (mo + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some((days * 86_400 + h * 3600 + mi * 60 + s) as f64)
}

/// Converts a Landgraf measurement file for `model` (the UR10, or any 6-joint model whose
/// nominal tool is the tracked point), registering tracker to base frame.
pub fn landgraf(text: &str, model: &dyn Model) -> Result<Imported, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(all) = records(text, ';', &mut errors) else {
        return Err(errors.finish());
    };
    let Some((header_line, header)) = all.first() else {
        return Err(vec![CsvError {
            line: 0,
            column: None,
            message: "empty file".into(),
        }]);
    };
    let header_line = *header_line;
    let n = model.joint_names().len();
    let Some(cols) = LandgrafColumns::find(header, header_line, model, &mut errors) else {
        return Err(errors.finish());
    };
    let mut raws = Vec::new();
    let mut rounded_stamps = 0usize;
    for (line, cells) in &all[1..] {
        if let Some(r) = cols.row(*line, cells, &mut errors) {
            rounded_stamps += usize::from(r.stamp.is_none());
            raws.push(r);
        }
    }
    if raws.is_empty() && errors.is_empty() {
        errors.push(header_line, None, "no data rows");
    }
    if !errors.is_empty() {
        return Err(errors.finish());
    }
    let nominal: Vec<Vector3<f64>> = raws
        .iter()
        .map(|r| nominal_mm(model, &r.joints_deg))
        .collect();
    let tracker: Vec<Vector3<f64>> = raws.iter().map(|r| r.tracker).collect();
    let Some(reg) = rigid_fit(&tracker, &nominal) else {
        return Err(vec![CsvError {
            line: 0,
            column: None,
            message: "cannot register tracker to base: fewer than three distinct positions, or \
                      all on one line"
                .into(),
        }]);
    };
    // Timestamps hold time only when every row has a full stamp; a spreadsheet-rounded
    // column (series B and C) would give every row the same second.
    let times = rounded_stamps == 0;
    let (rows, unc) = registered_rows(raws, &nominal, &reg, times, &mut errors);
    if !errors.is_empty() {
        return Err(errors.finish());
    }
    let (mean, max) = stats(&unc);
    let mut more: Vec<&str> = Vec::new();
    if times {
        more.push("t_s");
    }
    if rows.iter().any(|r| r.temp_c.is_some()) {
        more.push("temp_c");
    }
    if rows.iter().any(|r| r.std_mm.iter().any(Option::is_some)) {
        more.extend(["sx_mm", "sy_mm", "sz_mm"]);
    }
    let extra_columns: Vec<String> = cols.extras.iter().map(|(_, _, d)| d.to_string()).collect();
    let mut columns = spec_columns(n, &more);
    columns.extend(extra_columns.iter().cloned());
    let mut notes = vec![
        registration_note(rows.len(), model, &reg),
        format!(
            "uncalibrated error after registration (measured vs nominal model): mean {mean:.4} \
             mm, max {max:.4} mm"
        ),
    ];
    if !times {
        notes.push(format!(
            "{rounded_stamps} rows have no full YYYYMMDDhhmmss timestamp (the file stores them \
             rounded, e.g. 2,02011E+13): no t_s column written, so drift cannot be studied on \
             this file"
        ));
    }
    Ok(Imported {
        campaign: Campaign {
            layout: JointLayout::Serial { joints: n },
            columns,
            extra_columns,
            rows,
        },
        notes,
        uncalibrated_mean_mm: mean,
        uncalibrated_max_mm: max,
        registration: Some(reg),
    })
}

/// Where a Landgraf file has the columns the importer reads.
struct LandgrafColumns {
    width: usize,
    /// Timestamp, the six joints (rad), the tracker position (mm), in that order.
    required: Vec<&'static str>,
    req: Vec<usize>,
    temp: Option<usize>,
    /// The tracker's per-axis standard deviations, when the file has all three.
    std_cols: Vec<usize>,
    /// (column, its name in the file, its name in the campaign) of the metadata kept.
    extras: Vec<(usize, &'static str, &'static str)>,
    joint_names: Vec<String>,
}

/// One row of a Landgraf file, read and checked.
struct LandgrafRow {
    line: usize,
    joints_deg: Vec<f64>,
    tracker: Vector3<f64>,
    stamp: Option<f64>,
    temp_c: Option<f64>,
    /// The tracker's standard deviation per axis (tracker frame, mm), when the file has it.
    std: Option<Vector3<f64>>,
    extra: Vec<String>,
}

impl LandgrafColumns {
    /// The columns of the header; None (with the errors) when a required one is missing or
    /// the file or the model is not of this kind.
    fn find(
        header: &[String],
        header_line: usize,
        model: &dyn Model,
        errors: &mut Errors,
    ) -> Option<LandgrafColumns> {
        let header: Vec<&str> = header.iter().map(|h| h.trim()).collect();
        if header.len() < 2 {
            errors.push(
                header_line,
                None,
                "no ';' in the header: not a Landgraf measurement file",
            );
            return None;
        }
        let n = model.joint_names().len();
        if n != LANDGRAF_JOINTS.len() {
            errors.push(
                0,
                None,
                format!(
                    "the {} model has {n} joints; Landgraf files have 6",
                    model.name()
                ),
            );
            return None;
        }
        let mut required = vec!["Timestamp"];
        required.extend(LANDGRAF_JOINTS);
        required.extend(["measurement_x", "measurement_y", "measurement_z"]);
        let mut req = Vec::new();
        for name in &required {
            match find(&header, name) {
                Some(i) => req.push(i),
                None => errors.push(header_line, Some(name), "required column missing"),
            }
        }
        if !errors.is_empty() {
            return None;
        }
        let std_cols: Vec<usize> = [
            "measurement_std_x",
            "measurement_std_y",
            "measurement_std_z",
        ]
        .iter()
        .filter_map(|n| find(&header, n))
        .collect();
        Some(LandgrafColumns {
            width: header.len(),
            required,
            req,
            temp: find(&header, "measurement_temperature"),
            std_cols,
            extras: LANDGRAF_EXTRAS
                .iter()
                .filter_map(|(src, dst)| find(&header, src).map(|i| (i, *src, *dst)))
                .collect(),
            joint_names: (1..=n).map(|k| format!("q{k}_deg")).collect(),
        })
    }

    /// One data row; None (with its errors) when a cell does not read.
    fn row(&self, line: usize, cells: &[String], errors: &mut Errors) -> Option<LandgrafRow> {
        let cells: Vec<&str> = cells.iter().map(String::as_str).collect();
        if cells.len() != self.width {
            errors.push(
                line,
                None,
                format!("{} fields, the header has {}", cells.len(), self.width),
            );
            return None;
        }
        let read = |name: &str, cell: &str, errors: &mut Errors| {
            let x = number(cell, true);
            if x.is_none() {
                errors.push(
                    line,
                    Some(name),
                    format!("'{}' is not a finite number", shown(cell)),
                );
            }
            x
        };
        let v: Vec<Option<f64>> = self
            .required
            .iter()
            .zip(&self.req)
            .map(|(name, &c)| read(name, cells[c], errors))
            .collect();
        let mut ok = v.iter().all(Option::is_some);
        let temp_c = match self.temp {
            Some(c) if !cells[c].trim().is_empty() => {
                let t = read("measurement_temperature", cells[c], errors);
                ok &= t.is_some();
                t
            }
            _ => None,
        };
        let mut extra = Vec::with_capacity(self.extras.len());
        for &(c, src, _) in &self.extras {
            let cell = cells[c].trim();
            match number(cell, true) {
                _ if cell.is_empty() => extra.push(String::new()),
                Some(x) => extra.push(x.to_string()),
                None => {
                    // A required column kept as metadata too was reported above already.
                    if !self.required.contains(&src) {
                        read(src, cell, errors);
                    }
                    ok = false;
                }
            }
        }
        if !ok {
            return None;
        }
        let v: Vec<f64> = v.into_iter().flatten().collect();
        let joints_deg: Vec<f64> = v[1..7].iter().map(|r| r.to_degrees()).collect();
        check_limits(errors, line, &joints_deg, &self.joint_names, 0.0);
        // A blank or non-positive std is unknown, as DATA.md's sx_mm..sz_mm allow.
        let std = if self.std_cols.len() == 3 {
            let s: Vec<Option<f64>> = self
                .std_cols
                .iter()
                .map(|&c| number(cells[c], true).filter(|x| *x > 0.0))
                .collect();
            match s[..] {
                [Some(x), Some(y), Some(z)] => Some(Vector3::new(x, y, z)),
                _ => None,
            }
        } else {
            None
        };
        Some(LandgrafRow {
            line,
            joints_deg,
            tracker: Vector3::new(v[7], v[8], v[9]),
            stamp: stamp_seconds(cells[self.req[0]]),
            temp_c,
            std,
            extra,
        })
    }
}

/// The rows in the base frame of the registration, with their uncalibrated errors (against
/// `nominal`); t_s from the first stamp when `times`.
fn registered_rows(
    raws: Vec<LandgrafRow>,
    nominal: &[Vector3<f64>],
    reg: &Registration,
    times: bool,
    errors: &mut Errors,
) -> (Vec<Measurement>, Vec<f64>) {
    let t0 = raws
        .iter()
        .filter_map(|r| r.stamp)
        .fold(f64::INFINITY, f64::min);
    let mut rows = Vec::with_capacity(raws.len());
    let mut unc = Vec::with_capacity(raws.len());
    for (k, (r, nom)) in raws.into_iter().zip(nominal).enumerate() {
        let base = reg.rotation * r.tracker + reg.translation_mm;
        if base.norm() > 5000.0 {
            errors.push(
                r.line,
                None,
                "registered position more than 5 m from the base",
            );
        }
        unc.push((base - nom).norm());
        let mut m = row(r.line, (k + 1).to_string(), r.joints_deg, base);
        m.t_s = if times { r.stamp.map(|s| s - t0) } else { None };
        m.temp_c = r.temp_c;
        // Independent per-axis errors in the tracker frame, rotated into the base frame:
        // the variance of base axis i is sum_j R_ij^2 s_j^2 (the diagonal of R S R^T).
        if let Some(sd) = r.std {
            let var = sd.component_mul(&sd);
            m.std_mm = [0, 1, 2].map(|i| {
                let v: f64 = (0..3).map(|j| reg.rotation[(i, j)].powi(2) * var[j]).sum();
                Some(v.sqrt())
            });
        }
        m.extra = r.extra;
        rows.push(m);
    }
    (rows, unc)
}

/// The note that gives the tracker to base registration.
fn registration_note(poses: usize, model: &dyn Model, reg: &Registration) -> String {
    let r = &reg.rotation;
    format!(
        "{poses} poses; tracker to base registration (least squares against the nominal {} \
         forward kinematics): translation ({:.3}, {:.3}, {:.3}) mm, rotation rows \
         [{:.6} {:.6} {:.6}; {:.6} {:.6} {:.6}; {:.6} {:.6} {:.6}]",
        model.name(),
        reg.translation_mm.x,
        reg.translation_mm.y,
        reg.translation_mm.z,
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)]
    )
}

/// The setup label of each of `n` files for [`landgraf_setups`]: the first of the
/// `candidates` (e.g. the files' folder names, then their names) whose labels are all there
/// and all different, else 1, 2, ... in order.
pub fn setup_labels(candidates: &[Vec<Option<String>>], n: usize) -> Vec<String> {
    for labels in candidates {
        let usable = labels.len() == n
            && labels.iter().all(Option::is_some)
            && labels
                .iter()
                .enumerate()
                .all(|(i, x)| !labels[..i].contains(x));
        if usable {
            return labels.iter().flatten().cloned().collect();
        }
    }
    (1..=n).map(|k| k.to_string()).collect()
}

/// Several Landgraf files of one robot as one campaign of several instrument setups: each
/// file is read and registered on its own ([`landgraf`]), its rows get the file's `setup`
/// label and pose labels prefixed with it (`Series_A:17`), so the robot's parameters are
/// shared while each setup keeps its own base frame. Errors name the file by its index.
pub fn landgraf_setups(
    files: &[(String, &str)],
    model: &dyn Model,
) -> Result<Imported, (usize, Vec<CsvError>)> {
    let mut merged: Option<Imported> = None;
    for (k, (label, text)) in files.iter().enumerate() {
        if files[..k].iter().any(|(l, _)| l == label) {
            return Err((
                k,
                vec![CsvError {
                    line: 0,
                    column: None,
                    message: format!("setup label '{label}' is given to two files"),
                }],
            ));
        }
        let mut one = landgraf(text, model).map_err(|e| (k, e))?;
        for r in &mut one.campaign.rows {
            r.setup = label.clone();
            r.pose = format!("{label}:{}", r.pose);
        }
        if !one.campaign.columns.iter().any(|c| c == "setup") {
            one.campaign.columns.push("setup".into());
        }
        one.notes = one
            .notes
            .iter()
            .map(|n| format!("setup {label}: {n}"))
            .collect();
        merged = Some(match merged {
            None => one,
            Some(mut all) => {
                let n_all = all.campaign.rows.len() as f64;
                let n_one = one.campaign.rows.len() as f64;
                all.uncalibrated_mean_mm = (all.uncalibrated_mean_mm * n_all
                    + one.uncalibrated_mean_mm * n_one)
                    / (n_all + n_one);
                all.uncalibrated_max_mm = all.uncalibrated_max_mm.max(one.uncalibrated_max_mm);
                all.campaign.append(one.campaign).map_err(|m| {
                    (
                        k,
                        vec![CsvError {
                            line: 0,
                            column: None,
                            message: m,
                        }],
                    )
                })?;
                all.notes.extend(one.notes);
                // One registration per setup: the first stays as the campaign's.
                all
            }
        });
    }
    merged.ok_or_else(|| {
        (
            0,
            vec![CsvError {
                line: 0,
                column: None,
                message: "no files".into(),
            }],
        )
    })
}
