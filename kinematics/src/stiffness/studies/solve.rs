//! A structure solve with its report: node displacements and element cut loads.

use super::*;

/// Displacement of one node (mm, deg; global axes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeDisplacement {
    pub name: String,
    pub translation_mm: [f64; 3],
    pub rotation_deg: [f64; 3],
}

/// Cut load of one element (eq. 5.35): the load that the element transmits (its stiffness
/// times its deformation), at the origin of the element frame and in its axes (N, N m).
/// `null` in a rigid direction: the exact elimination carries that load without computing it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElementCutLoad {
    pub name: String,
    pub kind: String,
    pub group: String,
    pub nodes: [String; 2],
    pub force_n: [Option<f64>; 3],
    pub moment_nm: [Option<f64>; 3],
}

/// `paracal stiffness solve --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// What was solved (the file name, or `paragrip arm` with the pose).
    pub structure: String,
    /// Independent DOFs after eliminating the fixed and rigid directions.
    pub dofs: usize,
    pub method: String,
    /// Linear solves made (load iterations, fig. 5-9).
    pub solves: usize,
    /// Largest change of a displacement in the last load iteration, relative to the largest
    /// displacement (0 without load-dependent elements); the iteration stops below 1e-3 or
    /// after 3 solves.
    pub last_change: f64,
    pub residual: f64,
    /// Unloaded free motions that were pinned.
    pub free_modes: usize,
    pub nodes: Vec<NodeDisplacement>,
    pub elements: Vec<ElementCutLoad>,
    /// The PARAGRIP arm: the TCP's translation (mm) and its position (mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tcp_mm: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tcp_position_mm: Option<[f64; 3]>,
}

/// Solves `s` for `loads` and reports every node's displacement.
pub fn solve_report(
    s: &Structure,
    loads: &[NodeLoad],
    name: &str,
    tcp: Option<(usize, Vector3<f64>)>,
) -> Result<SolveReport, StiffnessError> {
    let sol = s.solve(loads, &SolveOptions::default())?;
    let nodes = s
        .nodes
        .iter()
        .zip(&sol.displacements)
        .map(|(n, d)| NodeDisplacement {
            name: n.name.clone(),
            translation_mm: [d[0] * 1e3, d[1] * 1e3, d[2] * 1e3],
            rotation_deg: [d[3].to_degrees(), d[4].to_degrees(), d[5].to_degrees()],
        })
        .collect();
    let elements = s
        .members
        .iter()
        .zip(&sol.cut_loads)
        .map(|(m, c)| ElementCutLoad {
            name: m.name.clone(),
            kind: m.element.kind().to_string(),
            group: m.group.clone(),
            nodes: [
                s.nodes[m.nodes.0].name.clone(),
                s.nodes[m.nodes.1].name.clone(),
            ],
            force_n: [c[0], c[1], c[2]],
            moment_nm: [c[3], c[4], c[5]],
        })
        .collect();
    Ok(SolveReport {
        structure: name.to_string(),
        dofs: sol.dofs,
        method: sol.method.to_string(),
        solves: sol.solves,
        last_change: sol.last_change,
        residual: sol.residual,
        free_modes: sol.free_modes,
        nodes,
        elements,
        tcp_mm: tcp.map(|(n, p)| mm(&sol.translation_at(s, n, &p))),
        tcp_position_mm: tcp.map(|(_, p)| mm(&p)),
    })
}
