//! One serde request per workflow: what `paracal identify | diagnose | evaluate` read from their
//! flags and what the server's jobs of the same names store as their parameters. Each request
//! has its defaults (`Default` and `#[serde(default)]` agree), refuses unknown fields, and
//! [`ModelChoice::build`] checks it against the model before any data is read, so a bad option
//! is the same error on the command line and in the API.
//!
//! Field names are the JSON names; the command line's flag is the same name in kebab case
//! (`max_effects` is `--max-effects`), except `robot` (`--model-file`, whose file the CLI
//! reads into this field) and `calibration` (`--params`).

use std::fmt;

use serde::de::{self, Deserializer};
use serde::{Deserialize, Serialize};

use crate::effects::{Augmented, Effect, EffectSpec};
use crate::identify::Residual;
use crate::mdh::{MdhModel, RobotDescription};
use crate::model::Model;
use crate::params::{parse_name_list, ParameterSet};

/// Why a workflow did not run.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkflowError {
    /// A field of the request is wrong: its JSON name (empty for unknown fields, which the
    /// message lists) and why.
    Field { field: String, message: String },
    /// The campaign cannot serve the request: no such arm, joint columns of another robot,
    /// no identification rows.
    Campaign(String),
    /// The method failed on valid input.
    Failed(String),
}

impl WorkflowError {
    pub fn field(field: &str, message: impl Into<String>) -> Self {
        WorkflowError::Field {
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// Whether the error is the user's input (a field or the campaign) rather than a
    /// failure of the method.
    pub fn is_input(&self) -> bool {
        !matches!(self, WorkflowError::Failed(_))
    }
}

impl fmt::Display for WorkflowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WorkflowError::Field { field, message } if field.is_empty() => f.write_str(message),
            WorkflowError::Field { field, message } => write!(f, "{field}: {message}"),
            WorkflowError::Campaign(m) | WorkflowError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for WorkflowError {}

/// A serde or axum message in a client's words: axum's prefix goes, and Rust's type names
/// become what a JSON client sends (`expected u8` is "expected a whole number from 0 to
/// 255", `expected struct NewCampaign with 2 elements` is "expected a JSON object").
pub fn plain_serde(msg: &str) -> String {
    let mut s = msg.to_string();
    for prefix in [
        "Failed to deserialize the JSON body into the target type: ",
        "Failed to deserialize query string: ",
        "Failed to parse the request body as JSON: ",
    ] {
        if let Some(rest) = s.strip_prefix(prefix) {
            s = rest.to_string();
        }
    }
    // `struct Name with N elements`, `struct variant Enum::Name`, `tuple struct Name`,
    // `tuple variant Enum::Name`, `enum Name`: what JSON each takes.
    for (kind, words) in [
        ("tuple struct ", "a JSON list"),
        ("tuple variant ", "a JSON list"),
        ("struct variant ", "a JSON object"),
        ("struct ", "a JSON object"),
        ("enum ", "one of the names this field takes"),
    ] {
        let marker = format!("expected {kind}");
        while let Some(at) = s.find(&marker) {
            let tail = &s[at + marker.len()..];
            let name_end = tail
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(tail.len());
            let mut end = at + marker.len() + name_end;
            // ` with 2 elements`: a count, then the word.
            if let Some(rest) = s[end..].strip_prefix(" with ") {
                let digits = rest.chars().take_while(char::is_ascii_digit).count();
                if digits > 0 && rest[digits..].starts_with(" element") {
                    end += " with ".len() + digits + " element".len();
                    if s[end..].starts_with('s') {
                        end += 1;
                    }
                }
            }
            s.replace_range(at..end, &format!("expected {words}"));
        }
    }
    let whole = |lo: &str, hi: &str| format!("a whole number from {lo} to {hi}");
    let names: [(&str, String); 12] = [
        ("u8", whole("0", "255")),
        ("u16", whole("0", "65535")),
        ("u32", whole("0", "4294967295")),
        ("u64", "a whole number, 0 or more".into()),
        ("usize", "a whole number, 0 or more".into()),
        ("i8", whole("-128", "127")),
        ("i16", whole("-32768", "32767")),
        ("i32", whole("-2147483648", "2147483647")),
        ("i64", "a whole number".into()),
        ("isize", "a whole number".into()),
        ("f32", "a number".into()),
        ("f64", "a number".into()),
    ];
    for (ty, words) in names {
        let marker = format!("expected {ty}");
        let mut from = 0;
        while let Some(rel) = s[from..].find(&marker) {
            let at = from + rel;
            let end = at + marker.len();
            let next = s[end..].chars().next();
            if next.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                from = end;
                continue;
            }
            let with = format!("expected {words}");
            s.replace_range(at..end, &with);
            from = at + with.len();
        }
    }
    for (serde_words, json_words) in [
        ("expected a sequence", "expected a JSON list"),
        ("expected a map", "expected a JSON object"),
    ] {
        let mut from = 0;
        while let Some(rel) = s[from..].find(serde_words) {
            let at = from + rel;
            let end = at + serde_words.len();
            if s[end..].chars().next().is_some_and(char::is_alphanumeric) {
                from = end;
                continue;
            }
            s.replace_range(at..end, json_words);
            from = at + json_words.len();
        }
    }
    s
}

/// Reads a request from JSON, naming the field of a wrong value (`level: invalid type:
/// string "two", expected a whole number from 0 to 255`) and listing unknown fields.
pub fn request_from_json<T: serde::de::DeserializeOwned>(
    value: serde_json::Value,
    fields: &[&str],
) -> Result<T, WorkflowError> {
    if let serde_json::Value::Object(map) = &value {
        let unknown: Vec<&str> = map
            .keys()
            .map(String::as_str)
            .filter(|k| !fields.contains(k))
            .collect();
        if !unknown.is_empty() {
            return Err(WorkflowError::Field {
                field: String::new(),
                message: format!(
                    "unknown parameter(s) {}; this kind takes {}",
                    unknown.join(", "),
                    fields.join(", ")
                ),
            });
        }
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let inner = plain_serde(&e.into_inner().to_string());
        // The top-level field is what the user names; deeper paths (robot.joints[2].a)
        // stay in the message.
        let field = path.split(['.', '[']).next().unwrap_or("").to_string();
        WorkflowError::Field {
            field: if field.is_empty() {
                "request".into()
            } else {
                field
            },
            message: if path.contains(['.', '[']) {
                format!("{path}: {inner}")
            } else {
                inner
            },
        }
    })
}

/// A workflow's request: its JSON field names (a test checks them against the serialized
/// default, which writes every field) and reading from JSON with [`request_from_json`].
pub trait Request: Serialize + serde::de::DeserializeOwned + Default {
    /// Field names as in the JSON, in declaration order.
    const FIELDS: &'static [&'static str];

    fn from_json(value: serde_json::Value) -> Result<Self, WorkflowError> {
        request_from_json(value, Self::FIELDS)
    }
}

/// Which model a workflow fits, on which arm, and which parameters are free: the part that
/// identify and diagnose share.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelChoice<'a> {
    pub model: Option<&'a str>,
    pub robot: Option<&'a RobotDescription>,
    pub fix: &'a [String],
    pub free: &'a [String],
    pub effects: &'a [String],
    pub level: u8,
}

/// The model of a choice with its starting parameters (nominal, free/fix applied).
pub struct BuiltModel {
    pub model: Box<dyn Model>,
    pub start: ParameterSet,
    pub effects: Vec<EffectSpec>,
}

impl ModelChoice<'_> {
    /// The base model: the robot described, else the one named, else `hybrid`.
    pub fn base_model(&self) -> Result<Box<dyn Model>, WorkflowError> {
        if let Some(desc) = self.robot {
            if let Some(name) = self.model {
                if name != desc.name {
                    return Err(WorkflowError::field(
                        "model",
                        format!(
                            "'{name}' names another model than the robot described ('{}'); \
                             give one of them",
                            desc.name
                        ),
                    ));
                }
            }
            let m = MdhModel::new(desc.clone())
                .map_err(|e| WorkflowError::field("robot", e.to_string()))?;
            return Ok(Box::new(m));
        }
        let name = self.model.unwrap_or("hybrid");
        crate::model_by_name(name).ok_or_else(|| {
            WorkflowError::field(
                "model",
                format!(
                    "unknown model '{name}'; known models: {} (or a robot description)",
                    crate::MODEL_NAMES.join(", ")
                ),
            )
        })
    }

    /// The model with its effects and level, and its starting parameters.
    pub fn build(&self) -> Result<BuiltModel, WorkflowError> {
        let base = self.base_model()?;
        let effects = parse_effect_list(self.effects)?;
        let model: Box<dyn Model> = if effects.is_empty() {
            base
        } else {
            let joints = base.joint_names();
            let list = effects
                .iter()
                .map(|e| Effect::from_spec(e, &joints))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|m| WorkflowError::field("effects", m))?;
            // An effect of another kind of robot would be fitted with parameters named
            // after joints this one lacks and move nothing.
            for (e, spec) in list.iter().zip(&effects) {
                e.fits_model(base.name()).map_err(|why| {
                    WorkflowError::field(
                        "effects",
                        format!(
                            "'{}' is not for the {} model: {why}",
                            spec.name,
                            base.name()
                        ),
                    )
                })?;
            }
            Box::new(
                Augmented::new_on(base.as_ref(), list)
                    .map_err(|m| WorkflowError::field("effects", m))?,
            )
        };
        // Level 3 (thesis eq. 4.51): the gravity sag of each pose from the stiffness model
        // is added to the kinematic model.
        let model = super::model_at_level(model, self.level)
            .map_err(|m| WorkflowError::field("level", m))?;
        let start = start_parameters(model.as_ref(), self.free, self.fix)?;
        Ok(BuiltModel {
            model,
            start,
            effects,
        })
    }
}

/// Nominal parameters with `free`, then `fix`, applied; at least one parameter stays free.
pub fn start_parameters(
    model: &dyn Model,
    free: &[String],
    fix: &[String],
) -> Result<ParameterSet, WorkflowError> {
    let mut set = ParameterSet::nominal(model.parameters());
    // A name in both lists is a contradiction the order of application would settle
    // silently.
    if let Some(both) = free.iter().find(|n| fix.contains(n)) {
        return Err(WorkflowError::field(
            "fix",
            format!("'{both}' is also in free; name a parameter in one of the two"),
        ));
    }
    for (field, list) in [("free", free), ("fix", fix)] {
        parse_name_list(&list.join(","), &set).map_err(|e| {
            // An unknown name's error lists the parameters already: name the model there.
            let text = e.to_string();
            let own = format!("the {} model has", model.name());
            WorkflowError::field(
                field,
                if text.contains("this model has") {
                    text.replace("this model has", &own)
                } else {
                    format!("{text} ({own} {})", set.names().join(", "))
                },
            )
        })?;
    }
    set.apply_free_fix(free, fix).map_err(|e| {
        let text = e.to_string();
        match text.split_once(": ") {
            Some((f, m)) if f == "free" || f == "fix" => WorkflowError::field(f, m),
            _ => WorkflowError::field("fix", text),
        }
    })?;
    if set.free_indices().is_empty() {
        return Err(WorkflowError::field(
            "fix",
            "all parameters are fixed; nothing to identify",
        ));
    }
    Ok(set)
}

/// Effects in the command line's syntax: a name, and harmonic orders of a transmission
/// effect after a colon joined by '+' (`transmission_phi4:3+5`).
pub fn parse_effect_list(items: &[String]) -> Result<Vec<EffectSpec>, WorkflowError> {
    let mut out = Vec::new();
    for item in items.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        let (name, orders) = match item.split_once(':') {
            Some((n, o)) => {
                let orders = o
                    .split('+')
                    .map(|h| {
                        h.trim().parse::<u32>().map_err(|_| {
                            WorkflowError::field(
                                "effects",
                                format!("{item}: '{h}' is not a harmonic order"),
                            )
                        })
                    })
                    .collect::<Result<Vec<u32>, _>>()?;
                // The same order twice would be the same two parameters.
                if let Some(h) = orders
                    .iter()
                    .enumerate()
                    .find_map(|(i, h)| orders[..i].contains(h).then_some(h))
                {
                    return Err(WorkflowError::field(
                        "effects",
                        format!("{item}: harmonic order {h} is given twice"),
                    ));
                }
                (n.trim().to_string(), Some(orders))
            }
            None => (item.to_string(), None),
        };
        out.push(EffectSpec {
            name,
            orders,
            t0_c: None,
        });
    }
    Ok(out)
}

/// Splits a comma-separated list (`"a, b,,c"` is a, b, c).
pub fn split_list(s: &str) -> Vec<String> {
    s.split(',')
        .map(|x| x.trim().to_string())
        .filter(|x| !x.is_empty())
        .collect()
}

// --- field readers: the forms a person types in JSON ------------------------------------

/// A list of names, as `"dl1,dxaxis"` or `["dl1", "dxaxis"]`.
pub(crate) fn names<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    Ok(optional_names(d)?.unwrap_or_default())
}

/// [`names`] where absent and null differ from an empty list (`only`: all candidates).
pub(crate) fn optional_names<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Option<Vec<String>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Names {
        Text(String),
        List(Vec<String>),
    }
    match Option::<Names>::deserialize(d) {
        Ok(None) => Ok(None),
        Ok(Some(Names::Text(s))) => Ok(Some(split_list(&s))),
        Ok(Some(Names::List(l))) => Ok(Some(l.iter().flat_map(|s| split_list(s)).collect())),
        Err(_) => Err(de::Error::custom(
            "a list of names, as \"a,b\" or [\"a\", \"b\"]",
        )),
    }
}

/// Numbers per joint, as `0.002`, `[0.003, 0.002, 0.002]` or `"0.003,0.002,0.002"` (the
/// command line's form); absent and null are `None`.
pub(crate) fn optional_numbers<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Option<Vec<f64>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Numbers {
        One(f64),
        List(Vec<f64>),
        Text(String),
    }
    let wrong = || de::Error::custom("a number or a list of numbers, as 0.002 or [0.003, 0.002]");
    match Option::<Numbers>::deserialize(d) {
        Ok(None) => Ok(None),
        Ok(Some(Numbers::One(x))) => Ok(Some(vec![x])),
        Ok(Some(Numbers::List(l))) => Ok(Some(l)),
        Ok(Some(Numbers::Text(s))) => split_list(&s)
            .iter()
            .map(|x| x.parse::<f64>().map_err(|_| wrong()))
            .collect::<Result<Vec<f64>, D::Error>>()
            .map(Some),
        Err(_) => Err(wrong()),
    }
}

/// An arm label, as `"1"` or `1`.
pub(crate) fn label<'de, D: Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    match Option::<serde_json::Value>::deserialize(d)? {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::String(s)) => Ok(Some(s)),
        Some(serde_json::Value::Number(n)) => Ok(Some(n.to_string())),
        Some(_) => Err(de::Error::custom("an arm label such as \"1\"")),
    }
}

/// A residual norm by name (`l2`, `linf` and their aliases).
pub fn parse_residual(s: &str) -> Result<Residual, WorkflowError> {
    Residual::parse(s)
        .ok_or_else(|| WorkflowError::field("residual", format!("'{s}' is not one of l2, linf")))
}

pub(crate) fn residual<'de, D: Deserializer<'de>>(d: D) -> Result<Residual, D::Error> {
    let s = String::deserialize(d)?;
    parse_residual(&s).map_err(|e| match e {
        WorkflowError::Field { message, .. } => de::Error::custom(message),
        other => de::Error::custom(other),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    /// Contradictions a person can type are refused with the field named, not settled by
    /// the order the lists are applied in.
    #[test]
    fn contradictory_requests_are_refused() {
        let hybrid = crate::model_by_name("hybrid").unwrap();
        let e = start_parameters(hybrid.as_ref(), &names(&["dl4"]), &names(&["dl4"]))
            .err()
            .unwrap();
        assert_eq!(
            e.to_string(),
            WorkflowError::field(
                "fix",
                "'dl4' is also in free; name a parameter in one of the two"
            )
            .to_string()
        );
        let e = parse_effect_list(&names(&["transmission_phi4:3+5+3"]))
            .err()
            .unwrap();
        assert!(
            e.to_string().contains("harmonic order 3 is given twice"),
            "{e}"
        );
        assert_eq!(
            parse_effect_list(&names(&["transmission_phi4:3+5"])).unwrap()[0].orders,
            Some(vec![3, 5])
        );
    }

    #[test]
    fn serde_messages_lose_rust_type_names() {
        assert_eq!(
            plain_serde("Failed to deserialize the JSON body into the target type: invalid length 0, expected struct NewCampaign with 2 elements at line 1 column 2"),
            "invalid length 0, expected a JSON object at line 1 column 2"
        );
        assert_eq!(
            plain_serde("invalid value: integer `-1`, expected u8"),
            "invalid value: integer `-1`, expected a whole number from 0 to 255"
        );
        assert_eq!(
            plain_serde("invalid type: string \"5\", expected usize"),
            "invalid type: string \"5\", expected a whole number, 0 or more"
        );
        assert_eq!(
            plain_serde("invalid type: string \"x\", expected struct RobotDescription"),
            "invalid type: string \"x\", expected a JSON object"
        );
        assert_eq!(
            plain_serde("invalid type: map, expected a sequence"),
            "invalid type: map, expected a JSON list"
        );
        assert_eq!(
            plain_serde("invalid type: string \"x\", expected struct variant Shape::Beam"),
            "invalid type: string \"x\", expected a JSON object"
        );
        assert_eq!(
            plain_serde("invalid length 1, expected tuple struct Pair with 2 elements"),
            "invalid length 1, expected a JSON list"
        );
        assert_eq!(
            plain_serde("invalid type: map, expected enum Axis"),
            "invalid type: map, expected one of the names this field takes"
        );
        // " with " not followed by a count stays: it may be the user's own text.
        assert_eq!(
            plain_serde("expected struct A with the element list"),
            "expected a JSON object with the element list"
        );
        assert_eq!(plain_serde("expected a mapping"), "expected a mapping");
        // Words that merely start like a type name stay.
        assert_eq!(plain_serde("expected u8x"), "expected u8x");
        assert_eq!(plain_serde("no type names here"), "no type names here");
    }
}
