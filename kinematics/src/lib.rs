//! The shared calibration core of Paracal: kinematic models, identification, EN ISO 9283
//! accuracy, observability and pose choice, synthetic campaigns and the campaign file format.
//!
//! Invariants: no I/O, no async, no SQL, no threads; builds for `wasm32-unknown-unknown`, so
//! the browser computes with the same code as the server.

pub mod accuracy;
pub mod campaign;
pub mod dataset;
pub mod diagnose;
pub mod effects;
pub mod export;
pub mod identify;
pub mod import;
pub mod least_squares;
pub mod mdh;
pub mod measure;
pub mod model;
pub mod model_info;
pub mod neighbours;
pub mod observability;
pub mod paragrip;
pub mod params;
pub(crate) mod records;
pub mod report;
pub mod rigid;
pub mod runner;
pub mod selfcal;
pub mod setups;
pub mod simulate;
pub mod stats;
pub mod stiffness;
pub mod workflow;

pub use model::{Model, Observation};
pub use params::{ParamSpec, ParameterSet, Unit};

/// The models known by name (`--model`).
pub fn model_by_name(name: &str) -> Option<Box<dyn Model>> {
    match name {
        "serial" => Some(Box::new(paragrip::SerialModel::new())),
        "hybrid" => Some(Box::new(paragrip::HybridModel::new())),
        "ur5" | "ur10" | "wam" => mdh::builtin(name).map(|m| Box::new(m) as Box<dyn Model>),
        _ => None,
    }
}

/// Names accepted by [`model_by_name`].
pub const MODEL_NAMES: &[&str] = &["serial", "hybrid", "ur5", "ur10", "wam"];
