//! The job kinds this build runs, by name: what the runner, the job submission and
//! `/api/job_kinds` look up. Kept apart from `kinds` so that the kinds, which the registry
//! lists, never import it.

use super::kinds::{self, JobKind};

/// The kinds this build runs.
pub static KINDS: &[&dyn JobKind] = &[
    &kinds::Identify,
    &kinds::Diagnose,
    &kinds::Evaluate,
    &kinds::ObservabilityKind,
    &kinds::SelectPoses,
    &super::kinds_selfcal::SelfcalIdentify,
    &super::kinds_selfcal::SelfcalSimulate,
    &super::kinds_measure::SphereFit,
    &super::kinds_measure::Register,
    &super::kinds_measure::Reduce,
    &super::kinds_measure::Drift,
    &super::kinds_stiffness::GravityMap,
    &super::kinds_stiffness::Influence,
    &super::kinds_stiffness::LoadCases,
    &super::kinds_stiffness::StiffnessIdentify,
];

pub fn kind(name: &str) -> Option<&'static dyn JobKind> {
    KINDS.iter().copied().find(|k| k.name() == name)
}

pub fn available_names() -> Vec<&'static str> {
    KINDS.iter().map(|k| k.name()).collect()
}
