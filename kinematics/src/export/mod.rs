//! Calibrations in the files that controllers, ROS and quality records read.
//!
//! - [`urdf`]: the serial robot as a URDF, its identified joint origins as the joints'
//!   `<origin>`, the base frame and the tool point as fixed joints (ROS REP-103 units: m, rad).
//! - [`ur`]: the `kinematics_parameters_file` YAML that Universal Robots' `ur_description`
//!   reads (shoulder ... wrist_3, each `x y z roll pitch yaw`).
//! - [`table`]: every parameter with its unit, standard deviation and, for serial robots,
//!   the absolute modified DH table, as CSV or JSON.
//!
//! Every export names the calibration it came from. What the target format cannot express
//! (an effect in a URDF, the measurement frame in a UR kinematics file) is returned as a
//! warning and written into the file as a comment beside the part it would modify, never
//! dropped silently.
//!
//! Pure: text in, text out; the CLI and the server write the files.
//!
//! References: ROS URDF XML specification (joint `origin` rpy is roll about x, pitch about
//! y, yaw about z, fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll)); Universal Robots,
//! `Universal_Robots_ROS2_Description`, `urdf/ur_macro.xacro` and
//! `config/ur10/default_kinematics.yaml`.

pub mod table;
pub mod ur;
pub mod urdf;

use nalgebra::Matrix3;

use crate::mdh::{MdhModel, RobotDescription};
use crate::model::Model;
use crate::report::CalibrationFile;

/// A target format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    Urdf,
    UrKinematics,
    TableCsv,
    TableJson,
}

/// The names the CLI and the API accept (`export urdf`, `/export/ur-kinematics`, ...).
pub const FORMAT_NAMES: &[&str] = &["urdf", "ur-kinematics", "table-csv", "table-json"];

impl ExportFormat {
    /// By name: `urdf`, `ur-kinematics`, `table-csv`, `table-json` (`table` is CSV).
    pub fn from_name(name: &str) -> Result<Self, String> {
        match name {
            "urdf" => Ok(ExportFormat::Urdf),
            "ur-kinematics" => Ok(ExportFormat::UrKinematics),
            "table" | "table-csv" => Ok(ExportFormat::TableCsv),
            "table-json" => Ok(ExportFormat::TableJson),
            other => Err(format!(
                "unknown export format '{other}': {}",
                FORMAT_NAMES.join(", ")
            )),
        }
    }

    /// File name extension.
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Urdf => "urdf",
            ExportFormat::UrKinematics => "yaml",
            ExportFormat::TableCsv => "csv",
            ExportFormat::TableJson => "json",
        }
    }

    /// The MIME type the server sends.
    pub fn content_type(self) -> &'static str {
        match self {
            ExportFormat::Urdf => "application/xml",
            ExportFormat::UrKinematics => "application/yaml",
            ExportFormat::TableCsv => "text/csv",
            ExportFormat::TableJson => "application/json",
        }
    }
}

/// An exported file: its text and what the format could not hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Export {
    pub format: ExportFormat,
    pub text: String,
    /// What the file cannot express; also written into the file as comments (except JSON,
    /// which carries them in its `warnings` field).
    pub warnings: Vec<String>,
}

/// Exports a calibration. `source` names where it came from (a file name, a job), and is
/// written into the file.
pub fn export(
    file: &CalibrationFile,
    format: ExportFormat,
    source: &str,
) -> Result<Export, String> {
    let calib = Calibrated::new(file, source)?;
    let mut out = match format {
        ExportFormat::Urdf => urdf::export(&calib),
        ExportFormat::UrKinematics => ur::export(&calib),
        ExportFormat::TableCsv => Ok(table::csv(&calib)),
        ExportFormat::TableJson => Ok(table::json(&calib)),
    }?;
    out.warnings
        .extend(crate::report::missing_parameters_warning(
            calib.model.parameters(),
            file,
        ));
    Ok(out)
}

/// A calibration resolved for export: the model, the parameter values, and for a serial
/// robot its chain.
pub(crate) struct Calibrated<'a> {
    pub file: &'a CalibrationFile,
    pub source: &'a str,
    pub model: Box<dyn Model>,
    /// The serial robot and its base parameters (SI, [`MdhModel`] order), when it is one.
    pub serial: Option<(MdhModel, Vec<f64>)>,
}

impl<'a> Calibrated<'a> {
    fn new(file: &'a CalibrationFile, source: &'a str) -> Result<Self, String> {
        let (model, params) = crate::workflow::calibrated_model(file).map_err(|e| e.to_string())?;
        let serial = match model.robot_description() {
            Some(desc) => {
                let chain = MdhModel::new(desc.clone()).map_err(|e| e.to_string())?;
                let p =
                    crate::effects::map_by_name(&params.specs, &params.si(), chain.parameters());
                Some((chain, p))
            }
            None => None,
        };
        Ok(Calibrated {
            file,
            source,
            model,
            serial,
        })
    }

    /// The serial chain, or the error a format that needs one gives.
    pub fn serial_or(&self, format: &str) -> Result<(&MdhModel, &[f64]), String> {
        match &self.serial {
            Some((m, p)) => Ok((m, p)),
            None => Err(format!(
                "{format} needs a serial robot (a modified DH chain: ur5, ur10, wam or a robot \
                 file); model '{}' is not one: use `export table`",
                self.file.model
            )),
        }
    }

    pub fn description(&self) -> Option<&RobotDescription> {
        self.serial.as_ref().map(|(m, _)| m.description())
    }

    /// One line naming the calibration: its source, model, level and effects.
    pub fn provenance(&self) -> String {
        let effects: Vec<String> = self
            .file
            .effect_list()
            .iter()
            .map(|e| e.name.clone())
            .collect();
        format!(
            "Paracal calibration from {}: model {}, level {}, {} parameters{}",
            self.source,
            self.file.model,
            self.file.level.unwrap_or(2),
            self.file.parameters.len(),
            if effects.is_empty() {
                String::new()
            } else {
                format!(", effects {}", effects.join(", "))
            }
        )
    }

    /// What a purely geometric format cannot hold: each effect of the model (with its
    /// parameter values) and the frames of further instrument setups.
    pub fn geometric_warnings(&self, format: &str) -> Vec<String> {
        let mut out = Vec::new();
        let joints = self.model.joint_names();
        for spec in self.file.effect_list() {
            // The effect's parameters, with the values the file has for them.
            let names: Vec<String> = crate::effects::Effect::from_spec(&spec, &joints)
                .map(|e| e.parameters(&joints).into_iter().map(|p| p.name).collect())
                .unwrap_or_default();
            let values: Vec<String> = self
                .file
                .parameters
                .iter()
                .filter(|p| names.contains(&p.name))
                .map(|p| format!("{} = {} {}", p.name, fmt_num(p.value), p.unit.symbol()))
                .collect();
            out.push(format!(
                "effect {} is not expressed in a {format} (a geometric chain); the controller \
                 must apply it itself{}",
                spec.name,
                if values.is_empty() {
                    String::new()
                } else {
                    format!(": {}", values.join(", "))
                }
            ));
        }
        let setups: Vec<&str> = self
            .file
            .parameters
            .iter()
            .filter(|p| crate::setups::is_setup_parameter(&p.name))
            .map(|p| p.name.as_str())
            .collect();
        if !setups.is_empty() {
            out.push(format!(
                "the base frames of the campaign's further instrument setups ({} parameters, \
                 setup.*) are not exported: the base frame is the first setup's",
                setups.len()
            ));
        }
        out
    }
}

/// URDF roll, pitch, yaw of a rotation: R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z).
/// At pitch = +-90 deg only roll - yaw (or roll + yaw) is defined; yaw is then set to 0.
pub fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    // R[2][0] = -sin(pitch); R[2][1] = cos(pitch) sin(roll); R[2][2] = cos(pitch) cos(roll);
    // R[1][0] = cos(pitch) sin(yaw); R[0][0] = cos(pitch) cos(yaw).
    let sp = (-r[(2, 0)]).clamp(-1.0, 1.0);
    let cp = r[(2, 1)].hypot(r[(2, 2)]);
    let pitch = sp.atan2(cp);
    if cp > 1e-12 {
        [
            r[(2, 1)].atan2(r[(2, 2)]),
            pitch,
            r[(1, 0)].atan2(r[(0, 0)]),
        ]
    } else {
        // Gimbal lock: R = Rz(yaw) Ry(+-90) Rx(roll) depends on roll -+ yaw only; with yaw
        // 0 the middle row of Ry(+-90) Rx(roll) is (0, cos roll, -sin roll).
        [(-r[(1, 2)]).atan2(r[(1, 1)]), pitch, 0.0]
    }
}

/// A number as the shortest text that reads back to the same f64; `0` for signed zero.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v}")
    }
}
