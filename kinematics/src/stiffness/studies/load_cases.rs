//! The identification load cases of the arm (Annex 9.6, 9.7, Table 9-6).

use super::*;

/// One load case of Table 9-5 / 9-6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadCaseRow {
    pub case: u32,
    pub joints_deg: [f64; 3],
    /// The structure's modification (Table 9-5).
    pub structure: String,
    /// `joint_a`, `joint_b` or `tcp`.
    pub at: String,
    pub force_n: [f64; 3],
    /// Measured direction: `x`, `y` or `z`.
    pub axis: String,
    /// Table 9-6, measured.
    pub measured_mm: f64,
    /// This model.
    pub modelled_mm: f64,
    /// Table 9-6, the thesis' model after its identification.
    pub thesis_modelled_mm: f64,
    /// Deviation of eq. 5.53-5.55 for this model.
    pub deviation: f64,
}

/// `paracal stiffness loadcases --json` and the `loadcases` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadCasesReport {
    pub cases: Vec<LoadCaseRow>,
    /// R of eq. 5.56 for this model and for the thesis' modelled values.
    pub residual: f64,
    pub thesis_residual: f64,
}

pub fn load_cases_report(a: &ArmStiffness) -> Result<LoadCasesReport, StiffnessError> {
    let cases = arm::load_cases();
    let mut rows = Vec::new();
    for c in &cases {
        let m = arm::model_load_case(a, c)?;
        let mut parts = Vec::new();
        if c.config.without_link3 {
            parts.push("link 3 removed");
        }
        if c.config.link5_fixed {
            parts.push("drive D0 and link 5 fixed");
        } else if c.config.d0_fixed {
            parts.push("drive D0 fixed");
        }
        let structure = if parts.is_empty() {
            "unmodified".to_string()
        } else {
            parts.join(", ")
        };
        rows.push(LoadCaseRow {
            case: c.case,
            joints_deg: c.joints_deg,
            structure,
            at: match c.at {
                arm::LoadPoint::JointA => "joint_a",
                arm::LoadPoint::JointB => "joint_b",
                arm::LoadPoint::Tcp => "tcp",
            }
            .into(),
            force_n: c.force,
            axis: ["x", "y", "z"][c.axis].into(),
            measured_mm: c.measured_mm,
            modelled_mm: m,
            thesis_modelled_mm: c.thesis_modelled_mm,
            deviation: super::super::analysis::load_case_deviation(c.measured_mm, m),
        });
    }
    let measured: Vec<f64> = rows.iter().map(|r| r.measured_mm).collect();
    let ours: Vec<f64> = rows.iter().map(|r| r.modelled_mm).collect();
    let thesis: Vec<f64> = rows.iter().map(|r| r.thesis_modelled_mm).collect();
    Ok(LoadCasesReport {
        residual: load_case_residual(&measured, &ours),
        thesis_residual: load_case_residual(&measured, &thesis),
        cases: rows,
    })
}
