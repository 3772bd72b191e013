//! How a measurement row of a campaign file becomes a row of the `measurements` table: its
//! columns ([`Col`]), those a file has values for ([`columns_for`]), and the batched
//! multi-row INSERT ([`insert`]) that stores a file's rows in the upload's transaction.

use std::collections::HashMap;

use kinematics::campaign::{Campaign, JointLayout, Measurement};
use serde_json::{Map, Value};
use sqlx::AnyConnection;

/// Values bound in one INSERT statement, under SQLite's limit of 32766 (PostgreSQL's is
/// 65535).
const MAX_BOUND_VALUES: usize = 32_000;

/// A column of `measurements`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Col {
    SetId,
    ArmId,
    Line,
    Pose,
    Cycle,
    Role,
    Phi(usize),
    QDeg,
    Position(usize),
    Orientation(usize),
    Ts,
    Payload,
    DirPhi(usize),
    DirQ,
    Temp,
    Setup,
    Std(usize),
    Extra,
}

impl Col {
    fn name(self) -> &'static str {
        match self {
            Col::SetId => "set_id",
            Col::ArmId => "arm_id",
            Col::Line => "line",
            Col::Pose => "pose",
            Col::Cycle => "cycle",
            Col::Role => "role",
            Col::Phi(k) => ["phi0_deg", "phi1_deg", "phi4_deg"][k.min(2)],
            Col::QDeg => "q_deg",
            Col::Position(k) => ["x_mm", "y_mm", "z_mm"][k.min(2)],
            Col::Orientation(k) => ["rx_deg", "ry_deg", "rz_deg"][k.min(2)],
            Col::Ts => "t_s",
            Col::Payload => "payload_kg",
            Col::DirPhi(k) => ["dir_phi0", "dir_phi1", "dir_phi4"][k.min(2)],
            Col::DirQ => "dir_q",
            Col::Temp => "temp_c",
            Col::Setup => "setup",
            Col::Std(k) => ["sx_mm", "sy_mm", "sz_mm"][k.min(2)],
            Col::Extra => "extra",
        }
    }
}

/// The columns this file has values for; the others stay NULL. Fewer bound values make a
/// 100,000-row upload markedly faster, and more rows fit in one statement.
fn columns_for(c: &Campaign) -> Vec<Col> {
    let mut cols = vec![
        Col::SetId,
        Col::ArmId,
        Col::Line,
        Col::Pose,
        Col::Cycle,
        Col::Role,
    ];
    let any = |f: &dyn Fn(&Measurement) -> bool| c.rows.iter().any(f);
    match c.layout {
        JointLayout::Paragrip => {
            cols.extend([Col::Phi(0), Col::Phi(1), Col::Phi(2)]);
            for k in 0..3 {
                if any(&|m| m.dir.get(k).copied().flatten().is_some()) {
                    cols.push(Col::DirPhi(k));
                }
            }
        }
        JointLayout::Serial { .. } => {
            cols.push(Col::QDeg);
            if any(&|m| m.dir.iter().any(Option::is_some)) {
                cols.push(Col::DirQ);
            }
        }
    }
    cols.extend([Col::Position(0), Col::Position(1), Col::Position(2)]);
    if any(&|m| m.orientation_deg.is_some()) {
        cols.extend([
            Col::Orientation(0),
            Col::Orientation(1),
            Col::Orientation(2),
        ]);
    }
    if any(&|m| m.t_s.is_some()) {
        cols.push(Col::Ts);
    }
    if any(&|m| m.payload_kg.is_some()) {
        cols.push(Col::Payload);
    }
    if any(&|m| m.temp_c.is_some()) {
        cols.push(Col::Temp);
    }
    if any(&|m| !m.setup.is_empty()) {
        cols.push(Col::Setup);
    }
    for k in 0..3 {
        if any(&|m| m.std_mm[k].is_some()) {
            cols.push(Col::Std(k));
        }
    }
    if !c.extra_columns.is_empty() {
        cols.push(Col::Extra);
    }
    cols
}

/// Inserts the rows of `c` as measurement set `set_id`, `arm_ids` the id of each arm label,
/// in batches of at most [`MAX_BOUND_VALUES`] bound values.
pub async fn insert(
    conn: &mut AnyConnection,
    c: &Campaign,
    set_id: i64,
    arm_ids: &HashMap<String, i64>,
) -> Result<(), sqlx::Error> {
    let cols = columns_for(c);
    let names: Vec<&str> = cols.iter().map(|col| col.name()).collect();
    let insert = format!("INSERT INTO measurements ({}) ", names.join(", "));
    let batch = (MAX_BOUND_VALUES / cols.len()).max(1);
    let anonymous = conn.backend_name() == "SQLite";
    for chunk in c.rows.chunks(batch) {
        let sql = format!(
            "{insert}VALUES {}",
            super::db::values_placeholders(chunk.len(), cols.len(), anonymous)
        );
        let mut q = sqlx::query(&sql);
        for m in chunk {
            for col in &cols {
                q = match *col {
                    Col::SetId => q.bind(set_id),
                    Col::ArmId => q.bind(arm_ids.get(&m.arm).copied()),
                    Col::Line => q.bind(m.line as i64),
                    Col::Pose => q.bind(m.pose.as_str()),
                    Col::Cycle => q.bind(i64::from(m.cycle)),
                    Col::Role => q.bind(m.role.as_str()),
                    Col::Phi(k) => q.bind(m.joints_deg.get(k).copied()),
                    Col::QDeg => q.bind(serde_json::to_string(&m.joints_deg).ok()),
                    Col::Position(k) => q.bind(m.position_mm[k]),
                    Col::Orientation(k) => q.bind(m.orientation_deg.map(|o| o[k])),
                    Col::Ts => q.bind(m.t_s),
                    Col::Payload => q.bind(m.payload_kg),
                    Col::DirPhi(k) => q.bind(m.dir.get(k).copied().flatten().map(i64::from)),
                    Col::DirQ => q.bind(
                        m.dir
                            .iter()
                            .any(Option::is_some)
                            .then(|| serde_json::to_string(&m.dir).ok())
                            .flatten(),
                    ),
                    Col::Temp => q.bind(m.temp_c),
                    Col::Setup => q.bind((!m.setup.is_empty()).then_some(m.setup.as_str())),
                    Col::Std(k) => q.bind(m.std_mm[k]),
                    Col::Extra => {
                        let extra: Map<String, Value> = c
                            .extra_columns
                            .iter()
                            .zip(&m.extra)
                            .map(|(k, v)| (k.clone(), Value::String(v.clone())))
                            .collect();
                        q.bind(Value::Object(extra).to_string())
                    }
                };
            }
        }
        q.execute(&mut *conn).await?;
    }
    Ok(())
}
