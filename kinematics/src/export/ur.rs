//! The calibrated UR robot as the `kinematics_parameters_file` of Universal Robots'
//! `ur_description` (`config/<ur_type>/default_kinematics.yaml`).
//!
//! `ur_macro.xacro` builds the chain from `base_link_inertia` (the controller's Base
//! frame, the DH frame 0) through `shoulder_pan_joint` ... `wrist_3_joint`: each joint's
//! `<origin>` is the YAML entry's `x y z` (m) and `roll pitch yaw` (rad, URDF fixed axes),
//! and the joint turns about its z axis. With the modified DH frames of [`crate::mdh`],
//! entry k is exactly the frame `Rx(alpha) Tx(a) Ry(beta) Rz(theta) Tz(d)` of joint k with
//! the identified values (the UR10's nominal table gives UR's own default file, wrist_2
//! `y = -0.1157, roll = pi/2`). `wrist_3_link` is the MDH frame 6, the frame of the tool
//! point.
//!
//! Not in the file, so written beside it as comments and warnings: the base frame (the
//! robot in the measurement frame) and the tool point, which belong to the measuring setup
//! and the tool, not to the robot.

use super::{fmt_num, rpy, Calibrated, Export, ExportFormat};

/// The entries of the file, in joint order.
pub const SEGMENTS: [&str; 6] = [
    "shoulder",
    "upper_arm",
    "forearm",
    "wrist_1",
    "wrist_2",
    "wrist_3",
];

pub(super) fn export(c: &Calibrated) -> Result<Export, String> {
    let (chain, p) = c.serial_or("a UR kinematics file")?;
    if chain.joint_count() != 6 {
        return Err(format!(
            "a UR kinematics file has 6 joints (shoulder ... wrist_3); robot '{}' has {}",
            chain.description().name,
            chain.joint_count()
        ));
    }
    let frames = chain
        .frames(p)
        .ok_or("the calibration's parameters do not fit the robot")?;
    let mut warnings = c.geometric_warnings("UR kinematics file");
    let name = &chain.description().name;
    if !name.starts_with("ur") {
        warnings.push(format!(
            "robot '{name}' is not a Universal Robots model: ur_description reads any 6-joint \
             chain in this form, under UR's joint names"
        ));
    }
    let [bx, by, bz] = [frames.base.1.x, frames.base.1.y, frames.base.1.z];
    let [br, bp, byaw] = rpy(&frames.base.0);
    warnings.push(format!(
        "the base frame (the robot in the measurement frame) is not part of a kinematics \
         file: x y z = {} {} {} m, roll pitch yaw = {} {} {} rad",
        fmt_num(bx),
        fmt_num(by),
        fmt_num(bz),
        fmt_num(br),
        fmt_num(bp),
        fmt_num(byaw)
    ));
    warnings.push(format!(
        "the tool point is not part of a kinematics file: {} {} {} m in wrist_3_link",
        fmt_num(frames.tool.x),
        fmt_num(frames.tool.y),
        fmt_num(frames.tool.z)
    ));
    let mut y = String::new();
    y.push_str(&format!("# {}\n", one_line(&c.provenance())));
    for w in &warnings {
        y.push_str(&format!("# warning: {}\n", one_line(w)));
    }
    let mut body = String::from("kinematics:\n");
    for (seg, f) in SEGMENTS.iter().zip(&frames.joints) {
        let [r, pi, yaw] = rpy(&f.0);
        body.push_str(&format!("  {seg}:\n"));
        for (k, v) in [
            ("x", f.1.x),
            ("y", f.1.y),
            ("z", f.1.z),
            ("roll", r),
            ("pitch", pi),
            ("yaw", yaw),
        ] {
            body.push_str(&format!("    {k}: {}\n", fmt_num(v)));
        }
    }
    // The UR driver compares this with the controller's calibration checksum and warns on
    // a mismatch; a Paracal calibration is not the controller's, so it has its own hash.
    let h = hash(&body);
    y.push_str(&body);
    y.push_str(&format!("  hash: calib_paracal_{h:016x}\n"));
    Ok(Export {
        format: ExportFormat::UrKinematics,
        text: y,
        warnings,
    })
}

/// FNV-1a of the text: the same calibration gives the same hash.
fn hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn one_line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}
