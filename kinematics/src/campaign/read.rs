//! The cells of a campaign row read and checked, and [`parse_campaign`](super::parse_campaign).

use super::*;

// ---------------------------------------------------------------------------------------
// Cells
// ---------------------------------------------------------------------------------------

/// The cells of one data row, with the checks every table applies. A failed check records
/// an error and clears `ok`; the row is then not kept.
pub(super) struct Row<'r, 'e> {
    pub(super) line: usize,
    pub(super) cells: &'r [Field],
    pub(super) errors: &'e mut Errors,
    pub(super) ok: bool,
}

impl<'r> Row<'r, '_> {
    pub(super) fn fail(&mut self, col: &Col, message: String) {
        self.ok = false;
        self.errors.push(self.line, Some(&col.name), message);
    }

    pub(super) fn raw(&self, col: &Col) -> &'r str {
        self.cells.get(col.index).map_or("", |f| f.text.as_str())
    }

    /// A non-empty label (arm, pose). A missing column makes the row unusable.
    pub(super) fn label(&mut self, col: Option<&Col>) -> Option<String> {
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
    pub(super) fn number(&mut self, col: &Col, required: bool) -> Option<f64> {
        match number_cell(self.raw(col)) {
            Ok(Some(v)) => Some(v),
            Ok(None) => {
                if required {
                    self.fail(col, "empty cell; a number is required".into());
                }
                None
            }
            Err(message) => {
                self.fail(col, message);
                None
            }
        }
    }

    pub(super) fn required_number(&mut self, col: Option<&Col>) -> Option<f64> {
        match col {
            Some(col) => self.number(col, true),
            None => {
                self.ok = false;
                None
            }
        }
    }

    pub(super) fn optional_number(&mut self, col: Option<&Col>) -> Option<f64> {
        col.and_then(|col| self.number(col, false))
    }

    /// An angle in [-360, 360] degrees.
    pub(super) fn angle(&mut self, col: Option<&Col>, required: bool) -> Option<f64> {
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
    pub(super) fn position(&mut self, cols: &[Option<Col>; 3]) -> Option<[f64; 3]> {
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
    pub(super) fn cycle(&mut self, col: Option<&Col>) -> Option<u32> {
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

    pub(super) fn role(&mut self, col: Option<&Col>) -> Option<Role> {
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
    pub(super) fn dir(&mut self, col: Option<&Col>) -> Option<i8> {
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
pub(super) fn parse_measurement(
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
        } else if kg > MAX_PAYLOAD_KG {
            row.fail(
                col,
                format!(
                    "payload {kg:e} kg is more than any robot arm carries (at most \
                     {MAX_PAYLOAD_KG} kg here); the column is in kg"
                ),
            );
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

/// The largest payload a row may give, kg: the heaviest industrial arms carry about 2.3 t
/// (a Fanuc M-2000iA/2300), so anything above 10 t is a wrong unit or a typing error, and
/// it would turn the compliance effects into nonsense rather than fail.
const MAX_PAYLOAD_KG: f64 = 10_000.0;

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
    // Per arm, the first row without a setup label and the first with one (line, label).
    type FirstRow = Option<(usize, String)>;
    let mut setup_lines: std::collections::BTreeMap<String, (FirstRow, FirstRow)> =
        std::collections::BTreeMap::new();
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
        if let Some(m) = &measurement {
            let (blank, labelled) = setup_lines.entry(m.arm.clone()).or_default();
            let first = if m.setup.is_empty() { blank } else { labelled };
            if first.is_none() {
                *first = Some((record.line, m.setup.clone()));
            }
        }
        rows.extend(measurement);
    }
    // One arm's rows label their setup all or none (DATA.md: each setup has its own base
    // frame, so a row without one would belong to no frame).
    for (arm, lines) in &setup_lines {
        if let (Some((blank, _)), Some((labelled, label))) = lines {
            errors.push(
                *blank,
                Some("setup"),
                format!(
                    "arm {arm:?}: no setup label, while line {labelled} labels setup \
                     {label:?}; label every row's setup or none"
                ),
            );
        }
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
