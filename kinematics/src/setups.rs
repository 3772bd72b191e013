//! Instrument setups: one campaign measured with the tracker or CMM placed at several spots
//! (the `setup` column of DATA.md). The robot's parameters are shared; each setup has its own
//! base frame. The first setup's frame is the model's own base frame (`base.x` .. `base.rz`
//! of a serial chain, `dx` .. `dphi0` of the PARAGRIP arm); every further setup adds a rigid
//! transform of the measured positions relative to it, six parameters
//! `setup.<label>.x, .y, .z` (mm) and `.rx, .ry, .rz` (deg):
//! `r_setup = Rx(rx) Ry(ry) Rz(rz) r + (x, y, z)`, the rotation convention of the serial
//! chains' base frame (`mdh.rs`).

use nalgebra::{Matrix3, Matrix3xX, Vector3};

use crate::model::{Model, Observation};
use crate::params::{ParamSpec, Unit};

/// The six parameters that place a model's base frame in the measuring instrument's frame:
/// the base translation and rotation of a serial chain (`base.x` .. `base.rz`); for the
/// PARAGRIP arm the offset `dx, dy, dz`, the tilts `dalpha, dbeta` and, about the vertical
/// axis, `dphi0` (a turn of the base and an offset of joint D0 are the same motion).
pub fn base_frame_parameters(model: &dyn Model) -> Result<Vec<String>, String> {
    let names: Vec<&str> = model.parameters().iter().map(|s| s.name.as_str()).collect();
    for set in [
        &[
            "base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz",
        ][..],
        &["dx", "dy", "dz", "dalpha", "dbeta", "dphi0"][..],
    ] {
        if set.iter().all(|n| names.contains(n)) {
            return Ok(set.iter().map(|s| s.to_string()).collect());
        }
    }
    Err(format!(
        "model {}: no base frame parameters (base.x .. base.rz or dx, dy, dz, dalpha, dbeta, \
         dphi0) to re-register",
        model.name()
    ))
}

/// The frame parameters of setup `label` (not the first setup).
pub fn setup_parameter_names(label: &str) -> [String; 6] {
    ["x", "y", "z", "rx", "ry", "rz"].map(|a| format!("setup.{label}.{a}"))
}

/// Whether a parameter name is a setup frame's (it belongs to a campaign, not to the robot).
pub fn is_setup_parameter(name: &str) -> bool {
    name.starts_with("setup.")
}

/// The frame parameters of each setup in order: the model's base frame for the first, the
/// `setup.<label>.*` parameters for the others.
pub fn frames_of(model: &dyn Model, labels: &[String]) -> Result<Vec<Vec<String>>, String> {
    let mut out = vec![base_frame_parameters(model)?];
    for l in labels.iter().skip(1) {
        out.push(setup_parameter_names(l).to_vec());
    }
    Ok(out)
}

/// A model measured from several setups: the base model's TCP, moved into setup
/// `obs.setup`'s frame.
pub struct SetupFrames {
    base: Box<dyn Model>,
    /// Labels of all setups; the first uses the base model's frame.
    labels: Vec<String>,
    specs: Vec<ParamSpec>,
}

fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
/// Derivatives of the elementary rotations.
fn drx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
}
fn dry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
}
fn drz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}

impl SetupFrames {
    /// `base` measured from the setups `labels` (at least two, distinct).
    pub fn new(base: Box<dyn Model>, labels: Vec<String>) -> Result<SetupFrames, String> {
        if labels.len() < 2 {
            return Err("setup frames need at least two setups".into());
        }
        for (i, l) in labels.iter().enumerate() {
            if labels[..i].contains(l) {
                return Err(format!("setup '{l}' is listed twice"));
            }
        }
        base_frame_parameters(base.as_ref())?;
        let mut specs = base.parameters().to_vec();
        for l in &labels[1..] {
            let [x, y, z, a, b, c] = setup_parameter_names(l);
            let what = format!("of setup {l} relative to setup {}", labels[0]);
            specs.push(ParamSpec::new(
                &x,
                Unit::Mm,
                1.0,
                &format!("x offset {what}"),
            ));
            specs.push(ParamSpec::new(
                &y,
                Unit::Mm,
                1.0,
                &format!("y offset {what}"),
            ));
            specs.push(ParamSpec::new(
                &z,
                Unit::Mm,
                1.0,
                &format!("z offset {what}"),
            ));
            specs.push(ParamSpec::new(
                &a,
                Unit::Deg,
                0.1,
                &format!("rotation about x {what}"),
            ));
            specs.push(ParamSpec::new(
                &b,
                Unit::Deg,
                0.1,
                &format!("rotation about y {what}"),
            ));
            specs.push(ParamSpec::new(
                &c,
                Unit::Deg,
                0.1,
                &format!("rotation about z {what}"),
            ));
        }
        Ok(SetupFrames {
            base,
            labels,
            specs,
        })
    }

    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    fn nb(&self) -> usize {
        self.base.parameters().len()
    }

    /// Offset of setup `k`'s (k >= 1) six parameters in the full vector.
    fn offset(&self, k: usize) -> usize {
        self.nb() + 6 * (k - 1)
    }

    /// Rotation and translation of the observation's setup (identity for the first).
    fn frame(&self, p: &[f64], obs: &Observation) -> Option<(usize, Matrix3<f64>, Vector3<f64>)> {
        let k = obs.setup;
        if k == 0 || k >= self.labels.len() {
            return None;
        }
        let o = self.offset(k);
        let r = rx(p[o + 3]) * ry(p[o + 4]) * rz(p[o + 5]);
        Some((o, r, Vector3::new(p[o], p[o + 1], p[o + 2])))
    }
}

impl Model for SetupFrames {
    fn name(&self) -> &str {
        self.base.name()
    }

    fn parameters(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn joint_names(&self) -> Vec<String> {
        self.base.joint_names()
    }

    fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64> {
        let r = self.base.position(&p[..self.nb()], obs);
        match self.frame(p, obs) {
            Some((_, rot, t)) => rot * r + t,
            None => r,
        }
    }

    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &Observation,
        columns: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let nb = self.nb();
        let base_cols: Vec<usize> = columns.iter().copied().filter(|&c| c < nb).collect();
        let (r, jb) = self.base.position_jacobian(&p[..nb], obs, &base_cols);
        let frame = self.frame(p, obs);
        let mut out = Matrix3xX::zeros(columns.len());
        let mut bi = 0;
        for (k, &c) in columns.iter().enumerate() {
            if c < nb {
                let col = jb.column(bi).into_owned();
                bi += 1;
                out.set_column(
                    k,
                    &match &frame {
                        Some((_, rot, _)) => rot * col,
                        None => col,
                    },
                );
                continue;
            }
            let Some((o, _, _)) = &frame else { continue };
            if c < *o || c >= o + 6 {
                continue;
            }
            let (a, b, g) = (p[o + 3], p[o + 4], p[o + 5]);
            let col = match c - o {
                i @ 0..=2 => {
                    let mut v = Vector3::zeros();
                    v[i] = 1.0;
                    v
                }
                3 => drx(a) * ry(b) * rz(g) * r,
                4 => rx(a) * dry(b) * rz(g) * r,
                _ => rx(a) * ry(b) * drz(g) * r,
            };
            out.set_column(k, &col);
        }
        let pos = match &frame {
            Some((_, rot, t)) => rot * r + t,
            None => r,
        };
        (pos, out)
    }

    fn joint_jacobian(&self, p: &[f64], obs: &Observation) -> Matrix3xX<f64> {
        let jq = self.base.joint_jacobian(&p[..self.nb()], obs);
        match self.frame(p, obs) {
            Some((_, rot, _)) => rot * jq,
            None => jq,
        }
    }

    fn encoder_noise(&self) -> Vec<f64> {
        self.base.encoder_noise()
    }

    fn nominal_inverse(&self, target: &Vector3<f64>) -> Option<Vec<f64>> {
        self.base.nominal_inverse(target)
    }

    fn linkage(&self, p: &[f64], q: &[f64]) -> Vec<Vector3<f64>> {
        self.base.linkage(&p[..self.nb().min(p.len())], q)
    }

    fn boxed_clone(&self) -> Option<Box<dyn Model>> {
        let base = self
            .base
            .boxed_clone()
            .or_else(|| crate::model_by_name(self.base.name()))?;
        SetupFrames::new(base, self.labels.clone())
            .ok()
            .map(|m| Box::new(m) as Box<dyn Model>)
    }

    fn joint_axes(&self, p: &[f64], q: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        self.base.joint_axes(&p[..self.nb().min(p.len())], q)
    }

    fn robot_description(&self) -> Option<&crate::mdh::RobotDescription> {
        self.base.robot_description()
    }
}
