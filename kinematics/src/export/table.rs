//! The calibration as a controller's parameter list: every parameter of the file with its
//! unit, standard deviation and whether it was identified; for a serial robot also the
//! nominal table entry it deviates from and the absolute value (nominal + deviation), and in
//! JSON the absolute modified DH table. The PARAGRIP parameters and the effects' are
//! deviations from the nominal model (thesis section 4.2: `dphi0`, `dl1`, ...), as named.
//!
//! Nothing is lost in a table: effects and setup frames are parameters like the others.

use serde_json::{json, Value};

use super::{fmt_num, Calibrated, Export, ExportFormat};
use crate::mdh::RobotDescription;

/// A parameter's nominal table entry in a serial robot's description (mm, deg), for the
/// base frame, the joints and the tool point; `None` for other parameters.
fn nominal_of(desc: &RobotDescription, name: &str) -> Option<f64> {
    let (head, field) = name.split_once('.')?;
    match head {
        "base" => {
            let i = ["x", "y", "z", "rx", "ry", "rz"]
                .iter()
                .position(|f| *f == field)?;
            Some(desc.base[i])
        }
        "tool" => {
            let i = ["x", "y", "z"].iter().position(|f| *f == field)?;
            Some(desc.tool_mm[i])
        }
        _ => {
            let k: usize = head.strip_prefix('j')?.parse().ok()?;
            let j = desc.joints.get(k.checked_sub(1)?)?;
            match field {
                "a" => Some(j.a_mm),
                "alpha" => Some(j.alpha_deg),
                "beta" => Some(0.0),
                "theta" => Some(j.theta_deg),
                "d" => Some(j.d_mm),
                _ => None,
            }
        }
    }
}

struct Row {
    name: String,
    unit: &'static str,
    value: f64,
    std: Option<f64>,
    free: bool,
    nominal: Option<f64>,
    description: String,
}

fn rows(c: &Calibrated) -> Vec<Row> {
    let specs = c.model.parameters();
    let desc = c.description();
    c.file
        .parameters
        .iter()
        .map(|p| Row {
            name: p.name.clone(),
            unit: p.unit.symbol(),
            value: p.value,
            std: p.std,
            free: p.free,
            nominal: desc.and_then(|d| nominal_of(d, &p.name)),
            description: specs
                .iter()
                .find(|s| s.name == p.name)
                .map(|s| s.description.clone())
                .unwrap_or_else(|| {
                    if crate::setups::is_setup_parameter(&p.name) {
                        "base frame of a further instrument setup".into()
                    } else {
                        String::new()
                    }
                }),
        })
        .collect()
}

/// `name,unit,value,std,free,nominal,absolute,description`, one row per parameter, after a
/// `#` line naming the calibration.
pub(super) fn csv(c: &Calibrated) -> Export {
    let mut out = format!("# {}\n", c.provenance().replace(['\n', '\r'], " "));
    out.push_str("name,unit,value,std,free,nominal,absolute,description\n");
    let opt = |v: Option<f64>| v.map(fmt_num).unwrap_or_default();
    for r in rows(c) {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            field(&r.name),
            r.unit,
            fmt_num(r.value),
            opt(r.std),
            r.free,
            opt(r.nominal),
            opt(r.nominal.map(|n| n + r.value)),
            field(&r.description)
        ));
    }
    Export {
        format: ExportFormat::TableCsv,
        text: out,
        warnings: vec![],
    }
}

/// The same rows as JSON, with the absolute MDH table of a serial robot.
pub(super) fn json(c: &Calibrated) -> Export {
    let params: Vec<Value> = rows(c)
        .into_iter()
        .map(|r| {
            let mut v = json!({
                "name": r.name,
                "unit": r.unit,
                "value": r.value,
                "std": r.std,
                "free": r.free,
                "description": r.description,
            });
            if let Some(n) = r.nominal {
                v["nominal"] = json!(n);
                v["absolute"] = json!(n + r.value);
            }
            v
        })
        .collect();
    let mdh = c.description().map(|d| {
        let abs = |name: String, nominal: f64| {
            nominal
                + c.file
                    .parameters
                    .iter()
                    .find(|p| p.name == name)
                    .map_or(0.0, |p| p.value)
        };
        let joints: Vec<Value> = d
            .joints
            .iter()
            .enumerate()
            .map(|(k, j)| {
                let n = |f: &str| format!("j{}.{f}", k + 1);
                json!({
                    "joint": k + 1,
                    "a_mm": abs(n("a"), j.a_mm),
                    "alpha_deg": abs(n("alpha"), j.alpha_deg),
                    "beta_deg": abs(n("beta"), 0.0),
                    "theta_deg": abs(n("theta"), j.theta_deg),
                    "d_mm": abs(n("d"), j.d_mm),
                })
            })
            .collect();
        let base: Vec<f64> = ["x", "y", "z", "rx", "ry", "rz"]
            .iter()
            .enumerate()
            .map(|(i, f)| abs(format!("base.{f}"), d.base[i]))
            .collect();
        let tool: Vec<f64> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(i, f)| abs(format!("tool.{f}"), d.tool_mm[i]))
            .collect();
        json!({
            "convention": "modified DH (Craig) with Hayati's beta: T_k = Rx(alpha) Tx(a) Ry(beta) Rz(theta + q) Tz(d); base T = Trans(x, y, z) Rx(rx) Ry(ry) Rz(rz)",
            "base": {"x_mm": base[0], "y_mm": base[1], "z_mm": base[2], "rx_deg": base[3], "ry_deg": base[4], "rz_deg": base[5]},
            "joints": joints,
            "tool_mm": tool,
        })
    });
    let v = json!({
        "calibration": c.provenance(),
        "source": c.source,
        "model": c.file.model,
        "level": c.file.level.unwrap_or(2),
        "effects": c.file.effect_list().iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
        "parameters": params,
        "mdh": mdh,
        "warnings": Vec::<String>::new(),
    });
    Export {
        format: ExportFormat::TableJson,
        text: format!("{v:#}\n"),
        warnings: vec![],
    }
}

/// A CSV field, quoted when it holds a comma, a quote or a line break (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
