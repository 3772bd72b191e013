//! The JSON description of a structure (serde types) and its validation. Units SI (m, Pa,
//! N/m, N m/rad, kg), like every interface of the stiffness model (the CLI converts
//! displacements to mm at output).
//!
//! ```json
//! {"nodes": [{"name": "base", "position": [0, 0, 0], "fixed": true},
//!            {"name": "tip", "position": [3, 0, 0]}],
//!  "elements": [{"name": "beam", "type": "beam", "nodes": ["base", "tip"],
//!                "e": 11e9, "g": 0.69e9, "shear_factor": 0.8333,
//!                "section": {"shape": "general", "a": 0.12, "iy": 3.6e-3, "iz": 4e-4, "it": 1e-3}}]}
//! ```
//! Element `position` defaults to the midpoint of its nodes, `rotation` (rows of the matrix
//! whose columns are the local axes) to x from the first node to the second, y horizontal
//! (`z_global x x`, global y for a vertical element), z = x cross y. A beam's `length` defaults
//! to the distance of its nodes. `fixed` is `true` or a list of DOFs (`"ux"`, ..., `"rz"`).
//! Predefined elements give `kx, ky, kz, krx, kry, krz` as numbers, `"rigid"` or `"free"`;
//! unspecified values are rigid (eq. 5.50).

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::elements::{Beam, Bearing, Element, Predefined, Section, Stiffness, VacuumGripper};
use super::{Member, Node, NodeLoad, StiffnessError, Structure, DOF_NAMES};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureSpec {
    pub nodes: Vec<NodeSpec>,
    pub elements: Vec<ElementSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub name: String,
    #[serde(default)]
    pub position: [f64; 3],
    #[serde(default)]
    pub fixed: Fixed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Fixed {
    All(bool),
    Dofs(Vec<String>),
}

impl Default for Fixed {
    fn default() -> Self {
        Fixed::All(false)
    }
}

/// An element of the structure JSON: the common fields and those of its `type`. Unknown
/// fields are refused (a misspelt `kz` would otherwise leave the direction rigid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "serde_json::Map<String, serde_json::Value>")]
pub struct ElementSpec {
    pub name: String,
    #[serde(default)]
    pub group: Option<String>,
    pub nodes: [String; 2],
    #[serde(default)]
    pub position: Option<[f64; 3]>,
    /// Rows of the rotation matrix; its columns are the local axes in global coordinates.
    #[serde(default)]
    pub rotation: Option<[[f64; 3]; 3]>,
    #[serde(flatten)]
    pub kind: ElementKind,
}

impl TryFrom<serde_json::Map<String, serde_json::Value>> for ElementSpec {
    type Error = String;

    fn try_from(mut map: serde_json::Map<String, serde_json::Value>) -> Result<Self, String> {
        // serde cannot refuse unknown fields through `flatten`: the common fields are taken
        // out here and the rest must be exactly the fields of the element's type.
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Common {
            name: String,
            #[serde(default)]
            group: Option<String>,
            nodes: [String; 2],
            #[serde(default)]
            position: Option<[f64; 3]>,
            #[serde(default)]
            rotation: Option<[[f64; 3]; 3]>,
        }
        let mut common = serde_json::Map::new();
        for key in ["name", "group", "nodes", "position", "rotation"] {
            if let Some(v) = map.remove(key) {
                common.insert(key.to_string(), v);
            }
        }
        let c: Common = serde_json::from_value(common.into()).map_err(|e| e.to_string())?;
        let kind: ElementKind = serde_json::from_value(map.into()).map_err(|e| {
            let also = if e.to_string().starts_with("unknown field") {
                " (and name, group, nodes, position, rotation)"
            } else {
                ""
            };
            format!("element '{}': {e}{also}", c.name)
        })?;
        Ok(ElementSpec {
            name: c.name,
            group: c.group,
            nodes: c.nodes,
            position: c.position,
            rotation: c.rotation,
            kind,
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ElementKind {
    Beam {
        e: f64,
        g: f64,
        section: Section,
        #[serde(default)]
        length: Option<f64>,
        /// Shear correction factor (default 1, eq. 5.40).
        #[serde(default)]
        shear_factor: Option<f64>,
        /// Neglect shear deformation (Euler-Bernoulli), e.g. to compare with frame programs.
        #[serde(default)]
        euler_bernoulli: bool,
    },
    Bearing(Bearing),
    Predefined {
        #[serde(default)]
        kx: Option<Stiffness>,
        #[serde(default)]
        ky: Option<Stiffness>,
        #[serde(default)]
        kz: Option<Stiffness>,
        #[serde(default)]
        krx: Option<Stiffness>,
        #[serde(default)]
        kry: Option<Stiffness>,
        #[serde(default)]
        krz: Option<Stiffness>,
    },
    VacuumGripper(VacuumGripper),
}

/// A load in the JSON (`--load`): node name, force (N) and moment (N m) in global axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    pub node: String,
    #[serde(default)]
    pub force: [f64; 3],
    #[serde(default)]
    pub moment: [f64; 3],
    /// Point of application of the force; default the node's reference point.
    #[serde(default)]
    pub point: Option<[f64; 3]>,
}

/// Default element frame: x from `a` to `b`, y horizontal, z = x cross y.
pub fn default_frame(a: &Vector3<f64>, b: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let x = (b - a).try_normalize(1e-12)?;
    let y = Vector3::z()
        .cross(&x)
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::y);
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl StructureSpec {
    /// Parses the JSON text of a structure.
    pub fn from_json(text: &str) -> Result<Self, StiffnessError> {
        serde_json::from_str(text)
            .map_err(|e| StiffnessError::Invalid(format!("structure JSON: {e}")))
    }

    /// Validates and builds the structure; errors name the node or element.
    pub fn build(&self) -> Result<Structure, StiffnessError> {
        let bad = |m: String| StiffnessError::Invalid(m);
        let mut index = HashMap::new();
        let mut nodes = Vec::with_capacity(self.nodes.len());
        for (i, n) in self.nodes.iter().enumerate() {
            if index.insert(n.name.as_str(), i).is_some() {
                return Err(bad(format!("node '{}' is defined twice", n.name)));
            }
            if !finite(&n.position) {
                return Err(bad(format!("node '{}': position is not finite", n.name)));
            }
            let fixed = match &n.fixed {
                Fixed::All(b) => [*b; 6],
                Fixed::Dofs(list) => {
                    let mut f = [false; 6];
                    for d in list {
                        let k = DOF_NAMES.iter().position(|x| x == d).ok_or_else(|| {
                            bad(format!(
                                "node '{}': unknown DOF '{d}' in fixed (use {})",
                                n.name,
                                DOF_NAMES.join(", ")
                            ))
                        })?;
                        f[k] = true;
                    }
                    f
                }
            };
            nodes.push(Node {
                name: n.name.clone(),
                position: Vector3::from(n.position),
                fixed,
            });
        }
        let mut members = Vec::with_capacity(self.elements.len());
        let mut names = HashMap::new();
        for e in &self.elements {
            let err = |m: String| bad(format!("element '{}': {m}", e.name));
            if names.insert(e.name.as_str(), ()).is_some() {
                return Err(err("is defined twice".into()));
            }
            let mut ids = [0usize; 2];
            for (k, nn) in e.nodes.iter().enumerate() {
                ids[k] = *index
                    .get(nn.as_str())
                    .ok_or_else(|| err(format!("unknown node '{nn}'")))?;
            }
            if ids[0] == ids[1] {
                return Err(err(format!("connects node '{}' to itself", e.nodes[0])));
            }
            let (pa, pb) = (nodes[ids[0]].position, nodes[ids[1]].position);
            let position = match e.position {
                Some(p) if !finite(&p) => return Err(err("position is not finite".into())),
                Some(p) => Vector3::from(p),
                None => (pa + pb) / 2.0,
            };
            let rotation = match e.rotation {
                Some(r) => {
                    let m = Matrix3::from_fn(|i, j| r[i][j]);
                    if !finite(m.as_slice())
                        || (m.transpose() * m - Matrix3::identity()).abs().max() > 1e-6
                        || m.determinant() < 0.0
                    {
                        return Err(err(
                            "rotation is not a proper rotation matrix (orthonormal, det +1)".into(),
                        ));
                    }
                    m
                }
                None => match default_frame(&pa, &pb) {
                    Some(m) => m,
                    None if !matches!(e.kind, ElementKind::Beam { .. }) => Matrix3::identity(),
                    None => {
                        return Err(err("its nodes coincide, so give the beam a rotation".into()))
                    }
                },
            };
            let element: Arc<dyn Element> = match &e.kind {
                ElementKind::Beam {
                    e: ym,
                    g,
                    section,
                    length,
                    shear_factor,
                    euler_bernoulli,
                } => {
                    section.validate().map_err(&err)?;
                    let l = length.unwrap_or((pb - pa).norm());
                    for (n, v) in [("e", *ym), ("g", *g), ("length", l)] {
                        if !(v.is_finite() && v > 0.0) {
                            return Err(err(format!("{n} = {v} must be positive")));
                        }
                    }
                    let k = shear_factor.unwrap_or(1.0);
                    if !(k.is_finite() && k > 0.0) {
                        return Err(err(format!("shear_factor = {k} must be positive")));
                    }
                    Arc::new(Beam {
                        length: l,
                        e: *ym,
                        g: *g,
                        section: section.properties(),
                        shear_factor: if *euler_bernoulli { f64::INFINITY } else { k },
                    })
                }
                ElementKind::Bearing(b) => {
                    b.validate().map_err(&err)?;
                    Arc::new(b.clone())
                }
                ElementKind::Predefined {
                    kx,
                    ky,
                    kz,
                    krx,
                    kry,
                    krz,
                } => {
                    let p = Predefined {
                        k: [kx, ky, kz, krx, kry, krz].map(|k| k.unwrap_or(Stiffness::RIGID)),
                    };
                    p.validate().map_err(&err)?;
                    Arc::new(p)
                }
                ElementKind::VacuumGripper(v) => {
                    v.validate().map_err(&err)?;
                    Arc::new(v.clone())
                }
            };
            let mut m = Member::new(
                &e.name,
                e.group.as_deref().unwrap_or(""),
                (ids[0], ids[1]),
                position,
                rotation,
                element,
            );
            m.group = e
                .group
                .clone()
                .unwrap_or_else(|| m.element.kind().to_string());
            members.push(m);
        }
        Ok(Structure { nodes, members })
    }

    /// Resolves loads given by node name.
    pub fn loads(&self, loads: &[LoadSpec]) -> Result<Vec<NodeLoad>, StiffnessError> {
        let names: Vec<&str> = self.nodes.iter().map(|n| n.name.as_str()).collect();
        resolve_loads(&names, loads)
    }
}

/// Resolves loads given by node name against the names of a structure's nodes (in index
/// order); an unknown name's message lists the nodes when there are few.
pub fn resolve_loads(names: &[&str], loads: &[LoadSpec]) -> Result<Vec<NodeLoad>, StiffnessError> {
    let index: HashMap<&str, usize> = names.iter().enumerate().map(|(i, &n)| (n, i)).collect();
    loads
        .iter()
        .map(|l| {
            let node = *index.get(l.node.as_str()).ok_or_else(|| {
                let known = if names.len() <= 30 {
                    format!("; the nodes are {}", names.join(", "))
                } else {
                    String::new()
                };
                StiffnessError::Invalid(format!("load: unknown node '{}'{known}", l.node))
            })?;
            if !finite(&l.force) || !finite(&l.moment) {
                return Err(StiffnessError::Invalid(format!(
                    "load on node '{}' is not finite",
                    l.node
                )));
            }
            Ok(NodeLoad {
                node,
                force: Vector3::from(l.force),
                moment: Vector3::from(l.moment),
                point: l.point.map(Vector3::from),
            })
        })
        .collect()
}

/// Parses and builds a structure from JSON text.
pub fn parse_structure(text: &str) -> Result<Structure, StiffnessError> {
    StructureSpec::from_json(text)?.build()
}
