//! The self-calibration table of DATA.md (object poses read by every arm's sensors).

use super::*;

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
