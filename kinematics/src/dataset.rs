//! From a parsed campaign to the samples the identification works on.

use nalgebra::Vector3;

use crate::accuracy::Sample;
use crate::campaign::{Campaign, JointLayout, Measurement, Role};
use crate::model::{Model, Observation};

/// The observation of one measured row (joints to radians, context columns kept).
pub fn observation(m: &Measurement) -> Observation {
    Observation {
        joints: m.joints_deg.iter().map(|d| d.to_radians()).collect(),
        t_s: m.t_s,
        payload_kg: m.payload_kg,
        dir: m.dir.clone(),
        temp_c: m.temp_c,
        setup: 0,
    }
}

pub fn sample(m: &Measurement) -> Sample {
    Sample {
        pose: m.pose.clone(),
        cycle: m.cycle,
        obs: observation(m),
        measured: Vector3::new(m.position_mm[0], m.position_mm[1], m.position_mm[2]) * 1e-3,
        std_m: match m.std_mm {
            [Some(x), Some(y), Some(z)] => Some(Vector3::new(x, y, z) * 1e-3),
            _ => None,
        },
    }
}

/// Identification and reference samples of one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmData {
    pub arm: String,
    pub identification: Vec<Sample>,
    pub reference: Vec<Sample>,
    /// The arm's instrument setups (`setup` column) in order of first appearance; one
    /// empty label when the file has none. Each sample's `obs.setup` indexes this list.
    pub setups: Vec<String>,
}

/// Picks the arm (the only one when `arm` is `None`) and checks that the file's joints fit the
/// model.
pub fn arm_data(
    campaign: &Campaign,
    arm: Option<&str>,
    model: &dyn Model,
) -> Result<ArmData, String> {
    let arms = campaign.arms();
    let arm = match arm {
        Some(a) => {
            if !arms.iter().any(|x| x == a) {
                return Err(format!(
                    "no arm '{a}' in the campaign; it has: {}",
                    arms.join(", ")
                ));
            }
            a.to_string()
        }
        None => match arms.as_slice() {
            [one] => one.clone(),
            [] => return Err("the campaign has no rows".into()),
            many => {
                return Err(format!(
                    "the campaign has several arms ({}); choose one with --arm",
                    many.join(", ")
                ))
            }
        },
    };
    let nj = model.joint_names().len();
    let ok = match &campaign.layout {
        JointLayout::Paragrip => crate::paragrip::is_paragrip(model),
        JointLayout::Serial { joints } => *joints == nj && !crate::paragrip::is_paragrip(model),
    };
    if !ok {
        return Err(format!(
            "the campaign's joint columns ({}) do not fit the {} model (joints {})",
            campaign.joint_column_names().join(", "),
            model.name(),
            model.joint_names().join(", ")
        ));
    }
    let rows = campaign.rows.iter().filter(|r| r.arm == arm);
    let mut identification = Vec::new();
    let mut reference = Vec::new();
    let mut setups: Vec<String> = Vec::new();
    for r in rows {
        let k = match setups.iter().position(|s| *s == r.setup) {
            Some(k) => k,
            None => {
                setups.push(r.setup.clone());
                setups.len() - 1
            }
        };
        let mut s = sample(r);
        s.obs.setup = k;
        match r.role {
            Role::Identification => identification.push(s),
            Role::Reference => reference.push(s),
        }
    }
    if setups.len() > 1 && setups.iter().any(String::is_empty) {
        let named: Vec<&str> = setups
            .iter()
            .filter(|s| !s.is_empty())
            .map(String::as_str)
            .collect();
        return Err(format!(
            "arm {arm}: rows without a setup label beside rows with one ({}); label every \
             row's setup or none",
            named.join(", ")
        ));
    }
    Ok(ArmData {
        arm,
        identification,
        reference,
        setups,
    })
}
