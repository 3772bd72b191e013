//! The influence analysis (section 5.4.3, eq. 5.57, Figure 5-23), single arm and handling system.

use super::*;

/// The components of the influence analysis (Figure 5-23): name, group, and for each member
/// name (without an `arm N: ` prefix) the directions that belong to the component.
/// (component, group, [(member, directions)]).
type Component = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static [usize])],
);

const COMPONENTS: &[Component] = &[
    ("drive D0", "actuators", &[("drive D0", &[5])]),
    ("drive 1", "actuators", &[("drive 1", &[0, 1, 2, 3, 4, 5])]),
    ("drive 4", "actuators", &[("drive 4", &[0, 1, 2, 3, 4, 5])]),
    ("drive D0 tilt", "base", &[("drive D0", &[3, 4])]),
    ("link 5", "base", &[("link 5", &[0, 1, 2, 3, 4, 5])]),
    ("link 1", "links", &[("link 1", &[0, 1, 2, 3, 4, 5])]),
    ("link 2", "links", &[("link 2", &[0, 1, 2, 3, 4, 5])]),
    ("link k", "links", &[("link k", &[0, 1, 2, 3, 4, 5])]),
    ("link 3", "links", &[("link 3", &[0, 1, 2, 3, 4, 5])]),
    ("link 4", "links", &[("link 4", &[0, 1, 2, 3, 4, 5])]),
    (
        "joint A0",
        "joints",
        &[
            ("joint A0 bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint A0 bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    (
        "joint A",
        "joints",
        &[
            ("joint A bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint A bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    (
        "joint B0",
        "joints",
        &[
            ("joint B0 bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint B0 bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    ("joint B", "joints", &[("joint B", &[0, 1, 2, 3, 4, 5])]),
    ("joint C", "joints", &[("joint C", &[0, 1, 2, 3, 4, 5])]),
    (
        "end-effector",
        "end-effector",
        &[("end-effector", &[0, 1, 2, 3, 4, 5])],
    ),
];

/// The groups of Figure 5-23, in the thesis' order.
pub const GROUPS: [&str; 5] = ["actuators", "base", "links", "joints", "end-effector"];

/// The thesis' shares (section 5.4.3 text): single arm and handling system; `None` where the
/// text gives no number (the OCR of the pie chart cannot be assigned to its slices).
fn thesis_share(variant: &str, group: &str) -> Option<f64> {
    match (variant, group) {
        ("arm", "actuators") => Some(0.41),
        ("arm", "base") => Some(0.25),
        ("arm", "links") => Some(0.12),
        ("arm", "joints") => Some(0.09),
        ("handling_system", "base") => Some(0.12),
        ("handling_system", "links") => Some(0.29),
        ("handling_system", "joints") => Some(0.21),
        _ => None,
    }
}

fn member_base_name(name: &str) -> &str {
    match name.split_once(": ") {
        Some((prefix, rest)) if prefix.starts_with("arm ") => rest,
        _ => name,
    }
}

/// Compliant directions of each member when only `parts` (component names) stay compliant.
fn keep_mask(s: &Structure, parts: &[&str]) -> Vec<[bool; 6]> {
    s.members
        .iter()
        .map(|m| {
            let base = member_base_name(&m.name);
            let mut keep = [false; 6];
            for (name, _, members) in COMPONENTS {
                if !parts.contains(name) {
                    continue;
                }
                for (mname, dirs) in *members {
                    if *mname == base {
                        for &d in *dirs {
                            keep[d] = true;
                        }
                    }
                }
            }
            keep
        })
        .collect()
}

/// |dx_i| / |dx| (eq. 5.57) of the point for each set of compliant components; every other
/// direction with stiffness is made rigid (free directions stay free).
fn influence_ratios(
    s: &Structure,
    loads: &[NodeLoad],
    node: usize,
    point: &Vector3<f64>,
    sets: &[Vec<&str>],
) -> Result<Vec<f64>, StiffnessError> {
    let masks: Vec<Vec<[bool; 6]>> = sets.iter().map(|set| keep_mask(s, set)).collect();
    influence_ratios_of_masks(s, loads, node, point, &masks)
}

/// [`influence_ratios`] for sets given as the compliant directions of each member.
fn influence_ratios_of_masks(
    s: &Structure,
    loads: &[NodeLoad],
    node: usize,
    point: &Vector3<f64>,
    masks: &[Vec<[bool; 6]>],
) -> Result<Vec<f64>, StiffnessError> {
    let opts = SolveOptions::default();
    let dx = s.solve(loads, &opts)?.translation_at(s, node, point).norm();
    let has_k: Vec<[bool; 6]> = s
        .members
        .iter()
        .map(|m| {
            let k = m.element.local_stiffness(None);
            std::array::from_fn(|d| k[(d, d)] > 0.0)
        })
        .collect();
    let mut t = s.clone();
    let mut out = Vec::with_capacity(masks.len());
    for keep in masks {
        for (i, m) in t.members.iter_mut().enumerate() {
            m.rigid_override = std::array::from_fn(|d| !keep[i][d] && has_k[i][d]);
        }
        let d = t
            .solve(loads, &opts)?
            .translation_at(&t, node, point)
            .norm();
        out.push(d / dx.max(f64::MIN_POSITIVE));
    }
    Ok(out)
}

/// `paracal stiffness influence --structure S.json --load ...`: the influence analysis
/// (eq. 5.57) of a structure of one's own for the given loads, at one node: each group of
/// elements (the elements' `group`; the structure JSON's default is the element type) alone
/// compliant, and each element alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StructureInfluenceReport {
    pub structure: String,
    /// The node whose translation is compared, and that translation with every element
    /// compliant (mm).
    pub at: String,
    pub displacement_mm: [f64; 3],
    pub groups: Vec<Share>,
    pub elements: Vec<Share>,
}

/// The influence analysis of a structure for one load case at node `at` (its reference
/// point). Shares are the ratios normalised to sum 1 over the groups, and over the elements.
pub fn structure_influence(
    s: &Structure,
    loads: &[NodeLoad],
    name: &str,
    at: usize,
) -> Result<StructureInfluenceReport, StiffnessError> {
    let point = s.nodes[at].position;
    let sol = s.solve(loads, &SolveOptions::default())?;
    let dx = sol.translation_at(s, at, &point);
    if dx.norm() == 0.0 {
        return Err(StiffnessError::Invalid(format!(
            "node '{}' does not move under the loads: no shares to compare",
            s.nodes[at].name
        )));
    }
    let group_of = |m: &super::Member| {
        if m.group.is_empty() {
            m.name.clone()
        } else {
            m.group.clone()
        }
    };
    let mut groups: Vec<String> = Vec::new();
    for m in &s.members {
        let g = group_of(m);
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let mask = |pick: &dyn Fn(&super::Member) -> bool| -> Vec<[bool; 6]> {
        s.members.iter().map(|m| [pick(m); 6]).collect()
    };
    let group_masks: Vec<Vec<[bool; 6]>> = groups
        .iter()
        .map(|g| mask(&|m| &group_of(m) == g))
        .collect();
    let element_masks: Vec<Vec<[bool; 6]>> = s
        .members
        .iter()
        .map(|e| mask(&|m| std::ptr::eq(m, e)))
        .collect();
    let shares = |names: Vec<(String, String)>, ratios: Vec<f64>| -> Vec<Share> {
        let sum: f64 = ratios.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        names
            .into_iter()
            .zip(ratios)
            .map(|((name, group), ratio)| Share {
                name,
                group,
                ratio,
                share: ratio / sum,
                share_in_group: 1.0,
                thesis_share: None,
            })
            .collect()
    };
    // One call for both lists: it solves the whole structure once for |dx|.
    let masks: Vec<Vec<[bool; 6]>> = group_masks.into_iter().chain(element_masks).collect();
    let mut group_ratios = influence_ratios_of_masks(s, loads, at, &point, &masks)?;
    let element_ratios = group_ratios.split_off(groups.len());
    Ok(StructureInfluenceReport {
        structure: name.to_string(),
        at: s.nodes[at].name.clone(),
        displacement_mm: mm(&dx),
        groups: shares(
            groups.iter().map(|g| (g.clone(), g.clone())).collect(),
            group_ratios,
        ),
        elements: shares(
            s.members
                .iter()
                .map(|m| (m.name.clone(), group_of(m)))
                .collect(),
            element_ratios,
        ),
    })
}

/// A share of the TCP (or object) displacement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Share {
    pub name: String,
    pub group: String,
    /// Mean over the samples of |dx_i| / |dx| (eq. 5.57), this set alone compliant.
    pub ratio: f64,
    /// Mean over the samples of the ratio normalised to sum 1 over the groups (for a group)
    /// or over all components (for a component): the slice of Figure 5-23.
    pub share: f64,
    /// Components: the ratio normalised over the components of its group (the sub-pies of
    /// Figure 5-23); groups: 1.
    pub share_in_group: f64,
    /// The thesis' share (section 5.4.3), where its text gives one.
    pub thesis_share: Option<f64>,
}

/// One variant of the influence analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfluenceVariant {
    /// `arm` or `handling_system`.
    pub variant: String,
    pub description: String,
    pub samples_used: usize,
    pub samples_skipped: usize,
    pub groups: Vec<Share>,
    pub components: Vec<Share>,
}

/// `paracal stiffness influence --json` and the `influence` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfluenceReport {
    pub samples: usize,
    pub force_n: f64,
    pub seed: u64,
    pub variants: Vec<InfluenceVariant>,
}

/// Influence request (defaults: the thesis' 100 samples).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InfluenceRequest {
    pub samples: usize,
    /// Magnitude of the random force on the TCP or the object, N.
    pub force_n: f64,
    pub seed: u64,
}

impl Default for InfluenceRequest {
    fn default() -> Self {
        InfluenceRequest {
            samples: 100,
            force_n: 50.0,
            seed: 1,
        }
    }
}

pub const MAX_SAMPLES: usize = 10_000;

impl InfluenceRequest {
    pub fn validate(&self) -> Result<(), String> {
        if self.samples == 0 || self.samples > MAX_SAMPLES {
            return Err(format!("samples: between 1 and {MAX_SAMPLES}"));
        }
        if !(self.force_n.is_finite() && self.force_n > 0.0 && self.force_n <= 1e4) {
            return Err("force_n: a positive force up to 10000 N".into());
        }
        Ok(())
    }
}

/// The sets solved per sample: each group, then each component.
fn influence_sets() -> Vec<Vec<&'static str>> {
    let mut sets: Vec<Vec<&str>> = GROUPS
        .iter()
        .map(|g| {
            COMPONENTS
                .iter()
                .filter(|c| c.1 == *g)
                .map(|c| c.0)
                .collect()
        })
        .collect();
    sets.extend(COMPONENTS.iter().map(|c| vec![c.0]));
    sets
}

fn summarise(
    variant: &str,
    description: String,
    rows: &[Vec<f64>],
    samples: usize,
) -> InfluenceVariant {
    let ng = GROUPS.len();
    let nc = COMPONENTS.len();
    let ok: Vec<&Vec<f64>> = rows.iter().filter(|r| r.len() == ng + nc).collect();
    let u = ok.len().max(1) as f64;
    let mean = |f: &dyn Fn(&Vec<f64>) -> f64| ok.iter().map(|r| f(r)).sum::<f64>() / u;
    let groups = (0..ng)
        .map(|g| Share {
            name: GROUPS[g].into(),
            group: GROUPS[g].into(),
            ratio: mean(&|r| r[g]),
            share: mean(&|r| r[g] / r[..ng].iter().sum::<f64>()),
            share_in_group: 1.0,
            thesis_share: thesis_share(variant, GROUPS[g]),
        })
        .collect();
    let components = (0..nc)
        .map(|c| {
            let group = COMPONENTS[c].1;
            let in_group: Vec<usize> = (0..nc).filter(|&k| COMPONENTS[k].1 == group).collect();
            Share {
                name: COMPONENTS[c].0.into(),
                group: group.into(),
                ratio: mean(&|r| r[ng + c]),
                share: mean(&|r| r[ng + c] / r[ng..].iter().sum::<f64>()),
                share_in_group: mean(&|r| {
                    r[ng + c] / in_group.iter().map(|&k| r[ng + k]).sum::<f64>()
                }),
                thesis_share: None,
            }
        })
        .collect();
    InfluenceVariant {
        variant: variant.into(),
        description,
        samples_used: ok.len(),
        samples_skipped: samples - ok.len(),
        groups,
        components,
    }
}

/// The handling system of the influence analysis: three arms around one rigid object.
#[derive(Debug, Clone, PartialEq)]
pub struct HandlingSystem {
    /// Distance of each arm's main axis from the system's centre, m.
    pub base_radius: f64,
    /// Distance of each gripping point from the object's centre, m.
    pub object_radius: f64,
    /// Range of the object centre's height over the arm bases, m, and of its horizontal
    /// offset from the system's centre (uniform in a disc), m.
    pub height: (f64, f64),
    pub offset: f64,
}

impl Default for HandlingSystem {
    /// ASSUMED layout (the thesis gives none in its text): arm axes 0.8 m from the centre at
    /// 120 deg, the object gripped 0.2 m from its centre, so the arms reach 0.45-0.75 m, as in
    /// Table 9-7's poses.
    fn default() -> Self {
        HandlingSystem {
            base_radius: 0.8,
            object_radius: 0.2,
            height: (0.3, 0.55),
            offset: 0.1,
        }
    }
}

/// Node index of the object in [`HandlingSystem::structure`].
pub fn object_node(s: &Structure) -> usize {
    s.nodes.len() - 1
}

impl HandlingSystem {
    /// The three arms holding the object with its centre at `center` (system frame, z up, the
    /// arm bases at z = 0): arm i stands at angle 120 i deg and grips the object at the point
    /// facing it; its end-effector connects to the object's node (reference point: the centre)
    /// instead of its own TCP node. `None` when a gripping point is outside an arm's workspace.
    pub fn structure(
        &self,
        a: &ArmStiffness,
        center: &Vector3<f64>,
        ws: &Workspace,
    ) -> Option<Result<Structure, StiffnessError>> {
        let mut nodes: Vec<Node> = Vec::new();
        let mut members: Vec<Member> = Vec::new();
        let mut object_refs = Vec::new();
        for i in 0..3 {
            let theta = 2.0 * std::f64::consts::PI * i as f64 / 3.0;
            let out = Vector3::new(theta.cos(), theta.sin(), 0.0);
            let base = out * self.base_radius;
            let rot = Matrix3::from_columns(&[-out, Vector3::z().cross(&-out), Vector3::z()]);
            let grip = center + out * self.object_radius;
            let local = rot.transpose() * (grip - base);
            let q = nominal_inverse(&local)?;
            if !ws.contains_deg(&q.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()) {
                return None;
            }
            let pose = match a.pose(&q, ArmConfig::default()) {
                Ok(p) => p,
                Err(e) => return Some(Err(e)),
            };
            let offset = nodes.len();
            let tcp = arm::node::TCP;
            for (k, n) in pose.structure.nodes.iter().enumerate() {
                if k == tcp {
                    continue;
                }
                nodes.push(Node {
                    name: format!("arm {}: {}", i + 1, n.name),
                    position: base + rot * n.position,
                    fixed: n.fixed,
                });
            }
            let map = |k: usize| if k < tcp { offset + k } else { usize::MAX };
            for m in &pose.structure.members {
                let mut mm = Member::new(
                    &format!("arm {}: {}", i + 1, m.name),
                    &m.group,
                    (map(m.nodes.0), map(m.nodes.1)),
                    base + rot * m.position,
                    rot * m.rotation,
                    Arc::clone(&m.element),
                );
                mm.rigid_override = m.rigid_override;
                if m.nodes.1 == tcp {
                    object_refs.push(members.len());
                }
                members.push(mm);
            }
        }
        let object = nodes.len();
        nodes.push(Node {
            name: "object".into(),
            position: *center,
            fixed: [false; 6],
        });
        for i in object_refs {
            members[i].nodes.1 = object;
        }
        Some(Ok(Structure { nodes, members }))
    }
}

/// The influence analysis (eq. 5.57) for the single arm and the handling system, averaged over
/// `req.samples` random poses (object positions) and random force directions.
pub fn influence_report(
    a: &ArmStiffness,
    req: &InfluenceRequest,
    runner: &dyn Runner,
    progress: StudyProgress,
) -> Option<InfluenceReport> {
    let ws = Workspace::default();
    let sets = influence_sets();
    let n = req.samples;
    // Arm: random poses and force directions, drawn up front (seeded), so a parallel runner
    // gives the same numbers.
    let poses = ws.random_deg(n, req.seed);
    let mut rng = rand::rngs::StdRng::seed_from_u64(req.seed);
    let dirs: Vec<Vector3<f64>> = (0..n)
        .map(|_| crate::stiffness::analysis::random_direction(&mut rng))
        .collect();
    let total = 2 * n;
    let arm_progress = |d: usize, _: usize| progress(d, total);
    let arm_rows = map_chunked(runner, n, 1, &arm_progress, &|i| {
        let Ok(pose) = a.pose(&poses[i].map(f64::to_radians), ArmConfig::default()) else {
            return Vec::new();
        };
        let load = NodeLoad {
            node: arm::node::TCP,
            force: dirs[i] * req.force_n,
            moment: Vector3::zeros(),
            point: Some(pose.tcp),
        };
        influence_ratios(&pose.structure, &[load], arm::node::TCP, &pose.tcp, &sets)
            .unwrap_or_default()
    })?;
    // Handling system: random object centres; a sample whose gripping points leave an arm's
    // workspace is drawn again (at most 50 times).
    let sys = HandlingSystem::default();
    let mut centers = Vec::with_capacity(n);
    let mut rng = rand::rngs::StdRng::seed_from_u64(req.seed.wrapping_add(1));
    for _ in 0..n {
        let mut found = None;
        for _ in 0..50 {
            let r = sys.offset * rng.random_range(0.0f64..1.0).sqrt();
            let t = rng.random_range(0.0..std::f64::consts::TAU);
            let c = Vector3::new(
                r * t.cos(),
                r * t.sin(),
                rng.random_range(sys.height.0..sys.height.1),
            );
            if sys.structure(a, &c, &ws).is_some() {
                found = Some(c);
                break;
            }
        }
        centers.push(found);
    }
    let sdirs: Vec<Vector3<f64>> = (0..n)
        .map(|_| crate::stiffness::analysis::random_direction(&mut rng))
        .collect();
    let sys_progress = |d: usize, _: usize| progress(n + d, total);
    let sys_rows = map_chunked(runner, n, 1, &sys_progress, &|i| {
        let Some(c) = centers[i] else {
            return Vec::new();
        };
        let Some(Ok(s)) = sys.structure(a, &c, &ws) else {
            return Vec::new();
        };
        let obj = object_node(&s);
        let load = NodeLoad {
            node: obj,
            force: sdirs[i] * req.force_n,
            moment: Vector3::zeros(),
            point: None,
        };
        influence_ratios(&s, &[load], obj, &c, &sets).unwrap_or_default()
    })?;
    Some(InfluenceReport {
        samples: n,
        force_n: req.force_n,
        seed: req.seed,
        variants: vec![
            summarise(
                "arm",
                format!(
                    "single arm, {n} random poses of the default workspace, a {} N force of \
                     random direction at the TCP",
                    req.force_n
                ),
                &arm_rows,
                n,
            ),
            summarise(
                "handling_system",
                format!(
                    "three arms at 120 deg, {} m from the centre, holding a rigid object at \
                     {} m from its centre with their end-effectors; {n} random object \
                     positions, a {} N force of random direction at the object's centre",
                    sys.base_radius, sys.object_radius, req.force_n
                ),
                &sys_rows,
                n,
            ),
        ],
    })
}
