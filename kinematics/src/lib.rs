//! The shared calibration core of Paracal: kinematic models, identification, EN ISO 9283
//! accuracy, observability and pose choice, synthetic campaigns and the campaign file format.
//!
//! Invariants: no I/O, no async, no SQL, no threads; builds for `wasm32-unknown-unknown`, so
//! the browser computes with the same code as the server.

pub mod accuracy;
pub mod campaign;
pub mod dataset;
pub mod identify;
pub mod model;
pub mod observability;
pub mod paragrip;
pub mod params;
pub mod report;
pub mod simulate;
pub mod workflow;

pub use model::{Model, Observation};
pub use params::{ParamSpec, ParameterSet, Unit};

/// The models known by name (`--model`).
pub fn model_by_name(name: &str) -> Option<Box<dyn Model>> {
    match name {
        "serial" => Some(Box::new(paragrip::SerialModel::new())),
        "hybrid" => Some(Box::new(paragrip::HybridModel::new())),
        _ => None,
    }
}

/// Names accepted by [`model_by_name`].
pub const MODEL_NAMES: &[&str] = &["serial", "hybrid"];
