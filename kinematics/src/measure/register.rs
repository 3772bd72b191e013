//! Rigid registration from the camera frame to the robot (frame) coordinate system through
//! reference marks probed with the SpaceProbe (thesis 4.3, Figure 4-7: the transformation
//! camera -> frame depends on the camera position and is repeated for every measurement).
//!
//! Least-squares rigid fit (Kabsch; Umeyama without scale): with the centred point sets
//! a (camera) and b (robot), H = sum a b^T = U S V^T, R = V D U^T, t = b_mean - R a_mean, with
//! D = diag(1, 1, det(V U^T)) so that R is a proper rotation. A best fit that needs a
//! reflection (det = -1) and fits clearly better than the best rotation means the marks are
//! mirrored (an axis sign or a handedness mistake in the nominal frame): refused.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use super::table::{read_table, Errors};
use super::{principal_extents, MeasureError, CAMERA_RANGE_MM};
use crate::campaign::CsvError;

/// Second principal extent over the first below this: the marks are "nearly collinear" and
/// the rotation about their line is undetermined (2 % is 20 mm off a 1 m line, which turns
/// 0.02 mm of probing noise into 1 mrad about that line).
const MIN_SPREAD_RATIO: f64 = 0.02;
/// Mutual distances that differ by more than this relative scale point to a unit mistake.
const SCALE_WARNING: f64 = 1e-3;

/// One probed mark, camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredMark {
    pub mark: String,
    pub line: usize,
    pub position_mm: [f64; 3],
}

/// One mark of the nominal frame, robot frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalMark {
    pub mark: String,
    pub position_mm: [f64; 3],
}

/// The nominal frame file: `{"frame": "...", "marks": [{"mark": "M1", "position_mm":
/// [x, y, z]}, ...]}`. Checked while it is deserialized (names not empty and unique,
/// positions within range), so a JSON reader such as serde_json reports each problem with
/// the line and column where it stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalFrame {
    /// Optional name of the target frame (e.g. "0" or "frame").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    #[serde(deserialize_with = "checked_marks")]
    pub marks: Vec<NominalMark>,
}

fn checked_marks<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<NominalMark>, D::Error> {
    struct Marks;
    impl<'de> Visitor<'de> for Marks {
        type Value = Vec<NominalMark>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a list of {\"mark\": name, \"position_mm\": [x, y, z]}")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out: Vec<NominalMark> = Vec::new();
            // serde_json places an error raised here just after the entry it is about;
            // the entry's number in the message makes that unambiguous.
            while let Some(mut m) = seq.next_element::<NominalMark>()? {
                let entry = out.len() + 1;
                m.mark = m.mark.trim().to_string();
                if m.mark.is_empty() {
                    return Err(de::Error::custom(format!(
                        "marks entry {entry}: mark name is empty"
                    )));
                }
                if let Some(first) = out.iter().position(|o| o.mark == m.mark) {
                    return Err(de::Error::custom(format!(
                        "marks entry {entry}: mark {:?} is listed twice (first as entry {})",
                        m.mark,
                        first + 1
                    )));
                }
                let p = m.position_mm;
                let norm = p[0].hypot(p[1]).hypot(p[2]);
                if norm.is_nan() || norm > CAMERA_RANGE_MM {
                    return Err(de::Error::custom(format!(
                        "marks entry {entry}: mark {:?}: position is {norm:.1} mm from the \
                         origin, beyond {CAMERA_RANGE_MM} mm",
                        m.mark
                    )));
                }
                out.push(m);
            }
            Ok(out)
        }
    }
    d.deserialize_seq(Marks)
}

/// p_robot = rotation * p_camera + translation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TransformData")]
pub struct RigidTransform {
    /// Row-major 3x3 proper rotation.
    pub rotation: [[f64; 3]; 3],
    pub translation_mm: [f64; 3],
}

#[derive(Deserialize)]
struct TransformData {
    rotation: [[f64; 3]; 3],
    translation_mm: [f64; 3],
}

impl TryFrom<TransformData> for RigidTransform {
    type Error = String;
    /// A transform read from a file must be a proper rotation: anything else would
    /// silently distort every position it is applied to.
    fn try_from(d: TransformData) -> Result<Self, String> {
        let t = RigidTransform {
            rotation: d.rotation,
            translation_mm: d.translation_mm,
        };
        let r = t.matrix();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        let det = r.determinant();
        if err.is_nan() || err >= 1e-6 || det.is_nan() || det <= 0.0 {
            return Err(format!(
                "rotation is not a proper rotation (|R^T R - I| = {err:.2e}, det = {:.6})",
                r.determinant()
            ));
        }
        if !d.translation_mm.iter().all(|v| v.is_finite()) {
            return Err("translation_mm is not finite".into());
        }
        Ok(t)
    }
}

impl RigidTransform {
    pub fn identity() -> Self {
        RigidTransform {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_mm: [0.0; 3],
        }
    }

    pub fn from_matrix(r: &Matrix3<f64>, t: &Vector3<f64>) -> Self {
        RigidTransform {
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            translation_mm: [t.x, t.y, t.z],
        }
    }

    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| self.rotation[i][j])
    }

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.matrix() * Vector3::from(p) + Vector3::from(self.translation_mm);
        [q.x, q.y, q.z]
    }

    /// Rotates a direction or a covariance axis (no translation).
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let q = self.matrix() * Vector3::from(v);
        [q.x, q.y, q.z]
    }
}

/// Residual of one mark after the fit: robot-frame fitted minus nominal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkResidual {
    pub mark: String,
    pub residual_mm: f64,
    pub residual_xyz_mm: [f64; 3],
    /// Line of the mark in the marks file.
    pub line: usize,
}

/// `paracal measure register` result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegisterReport {
    /// Row-major, camera -> robot.
    pub rotation: [[f64; 3]; 3],
    pub translation_mm: [f64; 3],
    pub marks: Vec<MarkResidual>,
    /// sqrt(mean |residual|^2) over the marks.
    pub rms_mm: f64,
    /// Noise per coordinate estimated from the fit, sqrt(SSR / (3n - 6)); None for 2 marks.
    pub sigma_mm: Option<f64>,
    /// Nominal marks that were not probed.
    pub unmeasured: Vec<String>,
    pub warnings: Vec<String>,
}

impl RegisterReport {
    pub fn transform(&self) -> RigidTransform {
        RigidTransform {
            rotation: self.rotation,
            translation_mm: self.translation_mm,
        }
    }
}

/// Reads `mark, x_mm, y_mm, z_mm` (camera frame; other columns ignored); no mark twice.
pub fn parse_marks(text: &str) -> Result<Vec<MeasuredMark>, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let mark = table.required("mark", &mut errors);
    let xyz = ["x_mm", "y_mm", "z_mm"].map(|n| table.required(n, &mut errors));
    let mut out: Vec<MeasuredMark> = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let mut row = table.cells(record, &mut errors);
        let label = row.label(mark);
        let p = row.point(xyz, CAMERA_RANGE_MM);
        let ok = row.ok;
        if let Some(label) = &label {
            if let Some(first) = seen.get(label) {
                errors.push(
                    record.line,
                    Some("mark"),
                    format!("mark {label:?} is already on line {first}"),
                );
                continue;
            }
            seen.insert(label.clone(), record.line);
        }
        if let (true, Some(label), Some(p)) = (ok, label, p) {
            out.push(MeasuredMark {
                mark: label,
                line: record.line,
                position_mm: p,
            });
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors.finish())
    }
}

/// Reads the marks file and registers it on the nominal frame.
pub fn register_csv(marks: &str, nominal: &NominalFrame) -> Result<RegisterReport, MeasureError> {
    let measured = parse_marks(marks)?;
    register(&measured, nominal)
}

/// Kabsch fit ([`crate::rigid::fit`]); `d` = +1 for the best rotation, -1 for the best
/// reflection. The callers have checked that the marks are not collinear; a set the fit
/// still refuses counts as fitting nothing (infinite sum of squares).
fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>], d: f64) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let handedness = if d < 0.0 {
        crate::rigid::Handedness::Reflection
    } else {
        crate::rigid::Handedness::Rotation
    };
    match crate::rigid::fit(a, b, handedness) {
        Some(f) => (f.rotation, f.translation, f.sum_of_squares),
        None => (Matrix3::identity(), Vector3::zeros(), f64::INFINITY),
    }
}

/// Registers the probed marks (camera frame) on the nominal frame (robot frame).
pub fn register(
    measured: &[MeasuredMark],
    nominal: &NominalFrame,
) -> Result<RegisterReport, MeasureError> {
    let mut errors = Vec::new();
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut used = Vec::new();
    for m in measured {
        match nominal.marks.iter().find(|n| n.mark == m.mark) {
            Some(n) => {
                a.push(Vector3::from(m.position_mm));
                b.push(Vector3::from(n.position_mm));
                used.push(m);
            }
            None => errors.push(CsvError {
                line: m.line,
                column: Some("mark".into()),
                message: format!("mark {:?} is not in the nominal frame", m.mark),
            }),
        }
    }
    if !errors.is_empty() {
        return Err(MeasureError::Input { errors });
    }
    if a.len() < 3 {
        return Err(MeasureError::degenerate(format!(
            "{} mark(s) probed; a rigid registration needs at least 3 that are not collinear",
            a.len()
        )));
    }
    let mut warnings = Vec::new();
    for (set, what) in [(&b, "nominal"), (&a, "probed")] {
        let (e, _) = principal_extents(set);
        if e[0].is_nan() || e[0] <= 0.0 || e[1] < MIN_SPREAD_RATIO * e[0] {
            return Err(MeasureError::degenerate(format!(
                "the {what} marks are nearly collinear (spread {:.3} mm along their line, {:.3} \
                 mm across): the rotation about that line is undetermined; probe a mark off the \
                 line",
                e[0], e[1]
            )));
        }
        if what == "nominal" && e[2] < MIN_SPREAD_RATIO * e[0] {
            warnings.push(
                "the marks are (nearly) coplanar: a mirrored nominal frame (an axis sign or \
                 handedness mistake) cannot be detected from them; a fourth mark off their plane \
                 would tell"
                    .to_string(),
            );
        }
    }
    let (r, t, ss) = kabsch(&a, &b, 1.0);
    let (_, _, ss_mirror) = kabsch(&a, &b, -1.0);
    let n = a.len() as f64;
    let rms = (ss / n).sqrt();
    let rms_mirror = (ss_mirror / n).sqrt();
    // A reflection that fits clearly better than every rotation: the marks are mirrored.
    // For coplanar marks both fit equally (reflection through their plane), hence the margin.
    if rms > 3.0 * rms_mirror + 0.01 {
        return Err(MeasureError::degenerate(format!(
            "the marks are mirrored: a reflection fits them with rms {rms_mirror:.4} mm, the \
             best rotation only with {rms:.4} mm; check an axis sign or the handedness of the \
             nominal frame, or the marks' names"
        )));
    }
    // Umeyama's scale, for a unit or probe-radius mistake.
    let am = a.iter().fold(Vector3::zeros(), |s, p| s + p) / n;
    let bm = b.iter().fold(Vector3::zeros(), |s, p| s + p) / n;
    let sa: f64 = a.iter().map(|p| (p - am).norm_squared()).sum();
    let sb: f64 = b.iter().map(|p| (p - bm).norm_squared()).sum();
    let scale = (sb / sa).sqrt();
    if (scale - 1.0).abs() > SCALE_WARNING && rms > 0.05 {
        warnings.push(format!(
            "the probed marks' spread is {scale:.5} times the nominal one: a unit mistake or a \
             wrong probe tip radius?"
        ));
    }
    let marks: Vec<MarkResidual> = used
        .iter()
        .zip(a.iter().zip(&b))
        .map(|(m, (p, q))| {
            let d = r * p + t - q;
            MarkResidual {
                mark: m.mark.clone(),
                residual_mm: d.norm(),
                residual_xyz_mm: [d.x, d.y, d.z],
                line: m.line,
            }
        })
        .collect();
    let unmeasured = nominal
        .marks
        .iter()
        .filter(|n| !used.iter().any(|m| m.mark == n.mark))
        .map(|n| n.mark.clone())
        .collect();
    let dof = 3 * a.len() as i64 - 6;
    let tr = RigidTransform::from_matrix(&r, &t);
    Ok(RegisterReport {
        rotation: tr.rotation,
        translation_mm: tr.translation_mm,
        marks,
        rms_mm: rms,
        sigma_mm: (dof > 0).then(|| (ss / dof as f64).sqrt()),
        unmeasured,
        warnings,
    })
}
