//! The parameter registry: every model parameter has a name, a unit, a nominal deviation and a
//! free/fixed flag.
//!
//! Interfaces (files, API, UI) use degrees and millimetres; the solver works in radians and
//! metres. That is the thesis' normalisation (section 4.6): with a characteristic length of
//! 1 m, a rotation of 1 mrad and a translation of 1 mm move the TCP by comparable amounts, so
//! the least-squares problem and the observability indices are not dominated by either kind.

use serde::{Deserialize, Serialize};

/// Unit of a parameter at the interface. Internally angles are radians and lengths metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Unit {
    #[serde(rename = "deg")]
    Deg,
    #[serde(rename = "mm")]
    Mm,
    /// Dimensionless (gains, scale factors).
    #[serde(rename = "1")]
    One,
    /// Compliance of a joint, rad per N m; shown as deg per kN m.
    #[serde(rename = "deg/kNm")]
    DegPerKnm,
    /// Length change per kelvin, shown as micrometre per metre and kelvin (ppm/K).
    #[serde(rename = "ppm/K")]
    PpmPerK,
    /// Drift per hour, mm/h at the interface, m/s inside.
    #[serde(rename = "mm/h")]
    MmPerH,
    /// Angular drift per hour, deg/h at the interface, rad/s inside.
    #[serde(rename = "deg/h")]
    DegPerH,
}

impl Unit {
    /// Factor that turns an interface value into the internal SI value.
    pub fn to_si(self) -> f64 {
        match self {
            Unit::Deg => std::f64::consts::PI / 180.0,
            Unit::Mm => 1e-3,
            Unit::One => 1.0,
            Unit::DegPerKnm => std::f64::consts::PI / 180.0 * 1e-3,
            Unit::PpmPerK => 1e-6,
            Unit::MmPerH => 1e-3 / 3600.0,
            Unit::DegPerH => std::f64::consts::PI / 180.0 / 3600.0,
        }
    }

    pub fn symbol(self) -> &'static str {
        match self {
            Unit::Deg => "deg",
            Unit::Mm => "mm",
            Unit::One => "1",
            Unit::DegPerKnm => "deg/kNm",
            Unit::PpmPerK => "ppm/K",
            Unit::MmPerH => "mm/h",
            Unit::DegPerH => "deg/h",
        }
    }
}

/// Description of one parameter of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ParamSpec {
    pub name: String,
    pub unit: Unit,
    /// Whether the parameter is identified by default.
    pub free_by_default: bool,
    /// A typical magnitude of the deviation in interface units (thesis Annex 9.3 for the arm),
    /// used for random truths, multi-start and the global search box.
    pub typical: f64,
    /// Short explanation for users.
    pub description: String,
}

impl ParamSpec {
    pub fn new(name: &str, unit: Unit, typical: f64, description: &str) -> Self {
        ParamSpec {
            name: name.to_string(),
            unit,
            free_by_default: true,
            typical,
            description: description.to_string(),
        }
    }

    pub fn fixed_by_default(mut self) -> Self {
        self.free_by_default = false;
        self
    }
}

/// Values of all parameters of a model (interface units) and which of them are free.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterSet {
    pub specs: Vec<ParamSpec>,
    /// Values in interface units (deg, mm, ...).
    pub values: Vec<f64>,
    pub free: Vec<bool>,
}

/// Error for an unknown parameter name or a bad value.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError(pub String);

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ParamError {}

impl ParameterSet {
    /// All deviations zero, free flags as the model's defaults.
    pub fn nominal(specs: &[ParamSpec]) -> Self {
        ParameterSet {
            specs: specs.to_vec(),
            values: vec![0.0; specs.len()],
            free: specs.iter().map(|s| s.free_by_default).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.specs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.specs.iter().position(|s| s.name == name)
    }

    fn index_or_err(&self, name: &str) -> Result<usize, ParamError> {
        self.index_of(name).ok_or_else(|| {
            let known: Vec<&str> = self.specs.iter().map(|s| s.name.as_str()).collect();
            ParamError(format!(
                "unknown parameter '{name}'; this model has: {}",
                known.join(", ")
            ))
        })
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.index_of(name).map(|i| self.values[i])
    }

    pub fn set(&mut self, name: &str, value: f64) -> Result<(), ParamError> {
        if !value.is_finite() {
            return Err(ParamError(format!(
                "parameter '{name}': value {value} is not finite"
            )));
        }
        let i = self.index_or_err(name)?;
        self.values[i] = value;
        Ok(())
    }

    pub fn set_free(&mut self, name: &str, free: bool) -> Result<(), ParamError> {
        let i = self.index_or_err(name)?;
        self.free[i] = free;
        Ok(())
    }

    /// Values in SI units (rad, m, ...), the solver's representation.
    pub fn si(&self) -> Vec<f64> {
        self.values
            .iter()
            .zip(&self.specs)
            .map(|(v, s)| v * s.unit.to_si())
            .collect()
    }

    /// Sets the values from an SI vector.
    pub fn set_si(&mut self, si: &[f64]) {
        for ((v, s), x) in self.values.iter_mut().zip(&self.specs).zip(si) {
            *v = x / s.unit.to_si();
        }
    }

    /// Frees the parameters in `free`, then fixes those in `fix` (a name in both ends up
    /// fixed). The error names the list: `free: unknown parameter ...`.
    pub fn apply_free_fix(&mut self, free: &[String], fix: &[String]) -> Result<(), ParamError> {
        for n in free {
            self.set_free(n, true)
                .map_err(|e| ParamError(format!("free: {e}")))?;
        }
        for n in fix {
            self.set_free(n, false)
                .map_err(|e| ParamError(format!("fix: {e}")))?;
        }
        Ok(())
    }

    pub fn free_indices(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.free[i]).collect()
    }

    pub fn names(&self) -> Vec<&str> {
        self.specs.iter().map(|s| s.name.as_str()).collect()
    }
}

/// Parses a comma separated list of parameter names (`--fix dl1,dxaxis`), checking each.
pub fn parse_name_list(list: &str, set: &ParameterSet) -> Result<Vec<String>, ParamError> {
    let mut out = Vec::new();
    for raw in list.split(',') {
        let name = raw.trim();
        if name.is_empty() {
            continue;
        }
        set.index_or_err(name)?;
        out.push(name.to_string());
    }
    Ok(out)
}
