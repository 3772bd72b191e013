//! The dashboard's wasm module. Everything the browser computes interactively goes through
//! here, with the same `kinematics` code as the server and the command line: forward
//! kinematics of a parameter set, the deviation of measured poses from it, the arm's stick
//! figure, the observability indices of the poses a user is editing, and the workspace check.
//!
//! The interface is deliberately plain for JavaScript: joint angles and positions travel as
//! flat `Float64Array`s (degrees and millimetres, pose after pose), structured answers as JSON
//! strings with the same field names as the server's results, and every error is a
//! JavaScript exception whose message names the parameter or pose at fault.

use kinematics::model::Observation;
use kinematics::observability::observability;
use kinematics::paragrip::{is_paragrip, Workspace};
use kinematics::report::{parameters_from_file, ParameterReport};
use kinematics::{Model, ParameterSet};
use wasm_bindgen::prelude::*;

/// Errors as plain strings so that the module's logic is testable natively; the exported
/// functions turn them into JavaScript exceptions.
type Result<T> = std::result::Result<T, String>;

/// The built-in models with their joints, parameter registries and workspaces, as JSON.
#[wasm_bindgen]
pub fn models() -> String {
    serde_json::to_string(&kinematics::model_info::ModelInfo::built_in())
        .unwrap_or_else(|_| "[]".into())
}

/// One model at one parameter set: what the 3D view, the deviation plots and the
/// observability editor compute with.
#[wasm_bindgen]
pub struct Arm {
    model: Box<dyn Model>,
    set: ParameterSet,
}

impl Arm {
    /// `parameters` is a JSON list as in an identification result (`[{"name", "unit",
    /// "value", "free"}]`, deg and mm); an empty list is the nominal model with the model's
    /// default free parameters.
    pub fn build(model: &str, parameters: &str) -> Result<Arm> {
        let m = kinematics::model_by_name(model).ok_or_else(|| {
            format!(
                "unknown model '{model}'; known models: {}",
                kinematics::MODEL_NAMES.join(", ")
            )
        })?;
        let list: Vec<ParameterReport> = if parameters.trim().is_empty() {
            Vec::new()
        } else {
            serde_json::from_str(parameters).map_err(|e| format!("parameters: {e}"))?
        };
        let set = if list.is_empty() {
            ParameterSet::nominal(m.parameters())
        } else {
            parameters_from_file(m.parameters(), &list)?
        };
        Ok(Arm { model: m, set })
    }

    fn observations(&self, joints_deg: &[f64]) -> Result<Vec<Observation>> {
        let n = self.model.joint_names().len();
        if !joints_deg.len().is_multiple_of(n) {
            return Err(format!(
                "joints: {} values is not a whole number of poses of {n} joints ({})",
                joints_deg.len(),
                self.model.joint_names().join(", ")
            ));
        }
        joints_deg
            .chunks(n)
            .enumerate()
            .map(|(k, q)| {
                if let Some(j) = q.iter().position(|v| !v.is_finite()) {
                    return Err(format!(
                        "pose {}: joint {} is not a finite number",
                        k + 1,
                        self.model.joint_names()[j]
                    ));
                }
                Ok(Observation::from_joints(
                    q.iter().map(|d| d.to_radians()).collect(),
                ))
            })
            .collect()
    }

    /// TCP positions (mm), three per pose.
    pub fn tcp_mm(&self, joints_deg: &[f64]) -> Result<Vec<f64>> {
        let p = self.set.si();
        let obs = self.observations(joints_deg)?;
        Ok(obs
            .iter()
            .flat_map(|o| {
                (self.model.position(&p, o) * 1e3)
                    .iter()
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect())
    }

    /// Measured minus modelled TCP position (mm), three per pose.
    pub fn deviations_mm(&self, joints_deg: &[f64], measured_mm: &[f64]) -> Result<Vec<f64>> {
        let model = self.tcp_mm(joints_deg)?;
        if measured_mm.len() != model.len() {
            return Err(format!(
                "measured: {} values for {} poses (3 per pose)",
                measured_mm.len(),
                model.len() / 3
            ));
        }
        Ok(measured_mm.iter().zip(&model).map(|(m, r)| m - r).collect())
    }

    /// Stick-figure points (mm) of each pose, [`Arm::linkage_points`] per pose.
    pub fn linkage_mm(&self, joints_deg: &[f64]) -> Result<Vec<f64>> {
        let p = self.set.si();
        let obs = self.observations(joints_deg)?;
        Ok(obs
            .iter()
            .flat_map(|o| {
                self.model
                    .linkage(&p, &o.joints)
                    .into_iter()
                    .flat_map(|v| [v.x * 1e3, v.y * 1e3, v.z * 1e3])
                    .collect::<Vec<_>>()
            })
            .collect())
    }

    /// Observability (singular values, O1..O5, rank) of the free parameters for the poses,
    /// as JSON in the shape of the server's `observability` result.
    pub fn observability_json(&self, joints_deg: &[f64]) -> Result<String> {
        let obs = self.observations(joints_deg)?;
        let columns = self.set.free_indices();
        if columns.is_empty() {
            return Err("all parameters are fixed".into());
        }
        if obs.is_empty() {
            return Err("no poses".into());
        }
        let report = observability(self.model.as_ref(), &self.set.si(), &obs, &columns);
        serde_json::to_string(&report).map_err(|e| e.to_string())
    }

    /// For each pose, whether it lies in the workspace (1) or not (0); all 1 for models
    /// without a workspace.
    pub fn in_workspace(&self, joints_deg: &[f64]) -> Result<Vec<u8>> {
        let n = self.model.joint_names().len();
        self.observations(joints_deg)?;
        let paragrip = is_paragrip(self.model.as_ref());
        let w = Workspace::default();
        Ok(joints_deg
            .chunks(n)
            .map(|q| u8::from(!paragrip || w.contains_deg(q)))
            .collect())
    }
}

#[wasm_bindgen]
impl Arm {
    #[wasm_bindgen(constructor)]
    pub fn new(model: &str, parameters: &str) -> std::result::Result<Arm, JsError> {
        Arm::build(model, parameters).map_err(|e| JsError::new(&e))
    }

    #[wasm_bindgen(getter)]
    pub fn model(&self) -> String {
        self.model.name().to_string()
    }

    #[wasm_bindgen(getter)]
    pub fn joint_count(&self) -> usize {
        self.model.joint_names().len()
    }

    /// Points per pose in [`Arm::linkage`]: 5 for the PARAGRIP arm (A0, A, C, TCP, B),
    /// joints + 2 for a serial robot (base, each joint, TCP).
    #[wasm_bindgen(getter)]
    pub fn linkage_points(&self) -> usize {
        let q = vec![0.0; self.model.joint_names().len()];
        self.model.linkage(&self.set.si(), &q).len()
    }

    /// Free parameter names, comma separated.
    #[wasm_bindgen(getter)]
    pub fn free_parameters(&self) -> String {
        self.set
            .free_indices()
            .iter()
            .map(|&i| self.set.specs[i].name.as_str())
            .collect::<Vec<_>>()
            .join(",")
    }

    pub fn tcp(&self, joints_deg: &[f64]) -> std::result::Result<Vec<f64>, JsError> {
        self.tcp_mm(joints_deg).map_err(|e| JsError::new(&e))
    }

    pub fn deviations(
        &self,
        joints_deg: &[f64],
        measured_mm: &[f64],
    ) -> std::result::Result<Vec<f64>, JsError> {
        self.deviations_mm(joints_deg, measured_mm)
            .map_err(|e| JsError::new(&e))
    }

    pub fn linkage(&self, joints_deg: &[f64]) -> std::result::Result<Vec<f64>, JsError> {
        self.linkage_mm(joints_deg).map_err(|e| JsError::new(&e))
    }

    pub fn observability(&self, joints_deg: &[f64]) -> std::result::Result<String, JsError> {
        self.observability_json(joints_deg)
            .map_err(|e| JsError::new(&e))
    }

    pub fn workspace_check(&self, joints_deg: &[f64]) -> std::result::Result<Vec<u8>, JsError> {
        self.in_workspace(joints_deg).map_err(|e| JsError::new(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::paragrip::boundary_poses_deg;

    fn flat(poses: &[[f64; 3]]) -> Vec<f64> {
        poses.iter().flatten().copied().collect()
    }

    #[test]
    fn the_nominal_tcp_is_the_stick_figures_tcp_and_the_spec_vector() {
        let arm = Arm::build("hybrid", "").unwrap();
        // KINEMATICS.md: phi = (0, 90, 0) deg gives the TCP at (lk, 0, l1) = (629.3, 0, 350).
        let tcp = arm.tcp_mm(&[0.0, 90.0, 0.0]).unwrap();
        approx::assert_abs_diff_eq!(
            tcp.as_slice(),
            [629.3, 0.0, 350.0].as_slice(),
            epsilon = 1e-9
        );
        let q = flat(&boundary_poses_deg(15));
        let tcp = arm.tcp_mm(&q).unwrap();
        let link = arm.linkage_mm(&q).unwrap();
        assert_eq!(link.len(), 15 * 5 * 3);
        for k in 0..15 {
            let t = &link[k * 15 + 9..k * 15 + 12];
            approx::assert_abs_diff_eq!(t, &tcp[3 * k..3 * k + 3], epsilon = 1e-9);
        }
    }

    #[test]
    fn deviations_of_the_truth_vanish_and_of_nominal_do_not() {
        let params = r#"[{"name":"dphi1","unit":"deg","value":0.3,"free":true},
                         {"name":"dx","unit":"mm","value":-0.7,"free":true}]"#;
        let truth = Arm::build("serial", params).unwrap();
        let nominal = Arm::build("serial", "").unwrap();
        let q = flat(&boundary_poses_deg(12));
        let measured = truth.tcp_mm(&q).unwrap();
        let d = truth.deviations_mm(&q, &measured).unwrap();
        assert!(d.iter().all(|v| v.abs() < 1e-9));
        let d = nominal.deviations_mm(&q, &measured).unwrap();
        assert!(d.iter().any(|v| v.abs() > 0.5), "{d:?}");
    }

    #[test]
    fn observability_equals_the_kinematics_crate_and_drops_with_fewer_poses() {
        let arm = Arm::build("hybrid", "").unwrap();
        let q = flat(&boundary_poses_deg(15));
        let o15: serde_json::Value =
            serde_json::from_str(&arm.observability_json(&q).unwrap()).unwrap();
        let o8: serde_json::Value =
            serde_json::from_str(&arm.observability_json(&q[..8 * 3]).unwrap()).unwrap();
        assert_eq!(o15["parameters"].as_array().unwrap().len(), 14);
        assert!(o15["indices"]["o1"].as_f64().unwrap() > 0.0);
        assert_ne!(o15["indices"]["o1"], o8["indices"]["o1"]);
    }

    #[test]
    fn bad_input_names_what_is_wrong() {
        assert!(Arm::build("scara", "")
            .err()
            .unwrap()
            .contains("unknown model 'scara'"));
        let e = Arm::build("serial", r#"[{"name":"dq","unit":"mm","value":1}]"#)
            .err()
            .unwrap();
        assert!(e.contains("dq"), "{e}");
        let arm = Arm::build("serial", "").unwrap();
        assert!(arm.tcp_mm(&[1.0, 2.0]).unwrap_err().contains("3 joints"));
        assert!(arm
            .tcp_mm(&[1.0, f64::NAN, 2.0])
            .unwrap_err()
            .contains("pose 1: joint phi1"));
        assert!(arm.deviations_mm(&[0.0, 90.0, 0.0], &[1.0]).is_err());
    }

    #[test]
    fn serial_robots_have_a_stick_figure_and_no_workspace_limits() {
        let arm = Arm::build("ur5", "").unwrap();
        let q = [0.0, -90.0, 0.0, -90.0, 0.0, 0.0];
        let link = arm.linkage_mm(&q).unwrap();
        assert_eq!(link.len(), 3 * (6 + 2));
        let tcp = arm.tcp_mm(&q).unwrap();
        approx::assert_abs_diff_eq!(&link[link.len() - 3..], tcp.as_slice(), epsilon = 1e-9);
        assert_eq!(arm.in_workspace(&q).unwrap(), vec![1]);
        let arm = Arm::build("hybrid", "").unwrap();
        assert_eq!(
            arm.in_workspace(&[0.0, 90.0, 0.0, 80.0, 0.0, 0.0]).unwrap(),
            vec![1, 0]
        );
    }
}
