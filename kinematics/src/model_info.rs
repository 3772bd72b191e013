//! What a model is, as the dashboard and the API show it: its joints, its parameter registry
//! and, for the PARAGRIP arm, its workspace. One type for `/api/models` (server) and the
//! wasm module's `models()` (web), so the two cannot drift apart.

use serde::Serialize;

use crate::paragrip::{is_paragrip, Workspace};
use crate::{Model, ParamSpec};

/// A model's joints (file columns `<name>_deg`), parameters and workspace.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ModelInfo {
    pub name: String,
    /// Joint names; the file columns are `<name>_deg`.
    pub joints: Vec<String>,
    pub parameters: Vec<ParamSpec>,
    /// Joint limits (deg) where the model has a workspace (the PARAGRIP arm).
    pub workspace: Option<WorkspaceInfo>,
}

/// The PARAGRIP arm's joint ranges and the allowed spread phi1 - phi4 (deg, [min, max]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WorkspaceInfo {
    #[cfg_attr(feature = "openapi", schema(value_type = [f64; 2]))]
    pub phi0_deg: (f64, f64),
    #[cfg_attr(feature = "openapi", schema(value_type = [f64; 2]))]
    pub phi1_deg: (f64, f64),
    #[cfg_attr(feature = "openapi", schema(value_type = [f64; 2]))]
    pub phi4_deg: (f64, f64),
    #[cfg_attr(feature = "openapi", schema(value_type = [f64; 2]))]
    pub spread_deg: (f64, f64),
}

impl ModelInfo {
    pub fn of(model: &dyn Model) -> ModelInfo {
        let workspace = is_paragrip(model).then(|| {
            let w = Workspace::default();
            WorkspaceInfo {
                phi0_deg: w.phi0_deg,
                phi1_deg: w.phi1_deg,
                phi4_deg: w.phi4_deg,
                spread_deg: w.spread_deg,
            }
        });
        ModelInfo {
            name: model.name().to_string(),
            joints: model.joint_names(),
            parameters: model.parameters().to_vec(),
            workspace,
        }
    }

    /// The built-in models ([`crate::MODEL_NAMES`]).
    pub fn built_in() -> Vec<ModelInfo> {
        crate::MODEL_NAMES
            .iter()
            .filter_map(|n| crate::model_by_name(n))
            .map(|m| ModelInfo::of(m.as_ref()))
            .collect()
    }
}
