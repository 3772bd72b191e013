//! The calibrated serial robot as a URDF (ROS URDF XML specification).
//!
//! Links and joints, from the root:
//! - `measurement_frame`: the instrument's frame the robot was measured in;
//! - `base_joint` (fixed): the identified base frame, `T_base` of [`crate::mdh`];
//! - `base_link`, then per joint k a joint named as the robot's joint (`q1` ...) from
//!   `link_{k-1}` (`base_link` for k = 1) to `link_k`, its `<origin>` the MDH frame
//!   `Rx(alpha) Tx(a) Ry(beta) Rz(theta) Tz(d)` with the identified values, turning about
//!   its z axis (`<axis xyz="0 0 1"/>`), so the joint's angle is the encoder reading;
//! - `tcp_joint` (fixed) to `tcp`: the identified tool point.
//!
//! Joint limits are not part of a calibration: the joints are `continuous` and the export
//! says so. Lengths in m, angles in rad (REP-103).

use super::{fmt_num, rpy, Calibrated, Export, ExportFormat};
use crate::mdh::Frame;

pub(super) fn export(c: &Calibrated) -> Result<Export, String> {
    let (chain, p) = c.serial_or("a URDF")?;
    let frames = chain
        .frames(p)
        .ok_or("the calibration's parameters do not fit the robot")?;
    let desc = chain.description();
    let joints = crate::model::Model::joint_names(chain);
    for (k, n) in joints.iter().enumerate() {
        if n == "base_joint" || n == "tcp_joint" || joints[..k].contains(n) {
            return Err(format!(
                "joint {}: the name '{n}' is taken (URDF joint names are unique; the export \
                 names the base and tool joints base_joint and tcp_joint)",
                k + 1
            ));
        }
    }
    let mut warnings = c.geometric_warnings("URDF");
    warnings.push(
        "joint limits are not part of a calibration: the joints are written as continuous".into(),
    );
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\"?>\n");
    x.push_str(&format!("<!-- {} -->\n", xml_comment(&c.provenance())));
    for w in &warnings {
        x.push_str(&format!("<!-- warning: {} -->\n", xml_comment(w)));
    }
    x.push_str(&format!(
        "<robot name=\"{}\">\n",
        xml_attr(&format!("{}_calibrated", desc.name))
    ));
    x.push_str("  <link name=\"measurement_frame\"/>\n");
    x.push_str(&joint(
        "base_joint",
        "fixed",
        "measurement_frame",
        "base_link",
        &frames.base,
    ));
    x.push_str("  <link name=\"base_link\"/>\n");
    for (k, f) in frames.joints.iter().enumerate() {
        let parent = if k == 0 {
            "base_link".to_string()
        } else {
            format!("link_{k}")
        };
        let child = format!("link_{}", k + 1);
        x.push_str(&joint(&joints[k], "continuous", &parent, &child, f));
        x.push_str(&format!("  <link name=\"{child}\"/>\n"));
    }
    let last = format!("link_{}", frames.joints.len());
    x.push_str(&joint(
        "tcp_joint",
        "fixed",
        &last,
        "tcp",
        &(nalgebra::Matrix3::identity(), frames.tool),
    ));
    x.push_str("  <link name=\"tcp\"/>\n");
    x.push_str("</robot>\n");
    Ok(Export {
        format: ExportFormat::Urdf,
        text: x,
        warnings,
    })
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, f: &Frame) -> String {
    let [r, pi, y] = rpy(&f.0);
    let t = f.1;
    let axis = if kind == "fixed" {
        String::new()
    } else {
        "    <axis xyz=\"0 0 1\"/>\n".to_string()
    };
    format!(
        "  <joint name=\"{}\" type=\"{kind}\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>\n{axis}  </joint>\n",
        xml_attr(name),
        fmt_num(t.x),
        fmt_num(t.y),
        fmt_num(t.z),
        fmt_num(r),
        fmt_num(pi),
        fmt_num(y),
    )
}

/// Text safe inside an XML attribute.
fn xml_attr(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Text safe inside an XML comment ("--" may not appear there).
fn xml_comment(s: &str) -> String {
    s.replace("--", "- -").replace('>', "&gt;")
}
