//! Stiffness by extended Matrix Structure Analysis (thesis section 5).
//!
//! A structure is a set of rigid nodes connected by compliant elements. Each element has a pose
//! (position and frame) and a local stiffness matrix from the catalog ([`elements`]); the
//! assembly generalises it by the adjoint transform (eq. 5.3-5.22) and superposes it into the
//! structure matrix (eq. 5.31). Base (fixed) DOFs are removed, joints are zero stiffness in
//! their free directions, and rigid directions are eliminated exactly (master-slave, as
//! OpenSees' transformation constraint handler does) instead of by a large number: with the
//! thesis' 1e9 a cantilever with one such joint is 1.2 % off in SI units.
//!
//! Generalisation point: the thesis generalises every node at the global origin O. Here each
//! node has a reference point (default O, which is exactly the thesis' formulation); the
//! adjoint transform is then taken from the element to the node's point. This is the same
//! mechanics with better conditioning for large frames, and node displacements come out at the
//! node's point (eq. 5.37 gives any other point).
//!
//! Units: SI inside (m, rad, N, N m). Interfaces convert.

#![allow(clippy::needless_range_loop)] // index-based numeric loops over DOFs

pub mod analysis;
pub mod arm;
pub mod elements;
pub mod gravity;
pub mod level3;
pub mod solver;
pub mod spec;
pub mod studies;

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

pub use elements::Element;

/// Skew-symmetric matrix of the cross product `r x .` (eq. 5.5).
pub fn skew(r: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

/// Displacement transfer `V_P` (eq. 5.4): the displacement at a point P, `r` from the
/// reference point, of a rigid body displaced by `dx` at the reference point is `V_P dx`.
pub fn transfer(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut v = Matrix6::identity();
    v.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(r)));
    v
}

/// Block-diagonal rotation `R` of eq. 5.9 (columns: the local axes in global coordinates).
pub fn rot6(r: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    m
}

/// Direction names of a node's or element's six DOFs.
pub const DOF_NAMES: [&str; 6] = ["ux", "uy", "uz", "rx", "ry", "rz"];

/// A rigid node. Its displacement is the translation of its reference point and its rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub name: String,
    /// Reference point, m (global frame).
    pub position: Vector3<f64>,
    /// Fixed DOFs (the base, supports).
    pub fixed: [bool; 6],
}

/// An element placed in the structure between two nodes.
#[derive(Debug, Clone)]
pub struct Member {
    pub name: String,
    /// Component group for the influence analysis (`links`, `joints`, ...).
    pub group: String,
    /// First and second node (the cut load acts on the second).
    pub nodes: (usize, usize),
    /// Origin of the element frame, m (global).
    pub position: Vector3<f64>,
    /// Element frame: columns are the local x, y, z axes in global coordinates.
    pub rotation: Matrix3<f64>,
    pub element: Arc<dyn Element>,
    /// Extra directions treated as rigid (the influence analysis, eq. 5.57).
    pub rigid_override: [bool; 6],
}

impl Member {
    pub fn new(
        name: &str,
        group: &str,
        nodes: (usize, usize),
        position: Vector3<f64>,
        rotation: Matrix3<f64>,
        element: Arc<dyn Element>,
    ) -> Self {
        Member {
            name: name.to_string(),
            group: group.to_string(),
            nodes,
            position,
            rotation,
            element,
            rigid_override: [false; 6],
        }
    }

    fn rigid(&self) -> [bool; 6] {
        let r = self.element.rigid_directions();
        std::array::from_fn(|i| r[i] || self.rigid_override[i])
    }

    /// `B = ^miR_0 V_{P,node}` (eq. 5.13) for one of the member's nodes: from the node's
    /// generalised displacement to the displacement at the element origin in element axes.
    fn b(&self, node_position: &Vector3<f64>) -> Matrix6<f64> {
        rot6(&self.rotation).transpose() * transfer(&(self.position - node_position))
    }
}

/// A structure: nodes and members.
#[derive(Debug, Clone, Default)]
pub struct Structure {
    pub nodes: Vec<Node>,
    pub members: Vec<Member>,
}

/// A load on a node: force (N) and moment (N m) in global axes, the force acting at `point`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeLoad {
    pub node: usize,
    pub force: Vector3<f64>,
    pub moment: Vector3<f64>,
    /// Point of application of the force, m; `None` = the node's reference point.
    pub point: Option<Vector3<f64>>,
}

impl NodeLoad {
    pub fn force(node: usize, force: Vector3<f64>) -> Self {
        NodeLoad {
            node,
            force,
            moment: Vector3::zeros(),
            point: None,
        }
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Solves at most (fig. 5-9); the thesis uses 3 (the first and two more).
    pub max_solves: usize,
    /// Stop when the largest relative change of a displacement is below this.
    pub tolerance: f64,
    /// Relative residual above which the pose counts as ill-conditioned.
    pub residual_tolerance: f64,
    /// From this many DOFs on, the sparse Cholesky is used.
    pub sparse_from: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            max_solves: 3,
            tolerance: 1e-3,
            residual_tolerance: 1e-9,
            sparse_from: 1000,
        }
    }
}

/// Errors of a stiffness solve.
#[derive(Debug, Clone, PartialEq)]
pub enum StiffnessError {
    /// The structure is inconsistent (bad node index, bad element data).
    Invalid(String),
    /// The structure has a free motion that the load excites: a mechanism, not solvable.
    /// `motion` lists the largest components of the free motion (node, DOF, relative size).
    Mechanism {
        message: String,
        motion: Vec<(String, &'static str, f64)>,
    },
    /// The linear system is too ill-conditioned for a trustworthy result (thesis 5.2.3).
    IllConditioned { residual: f64 },
}

impl std::fmt::Display for StiffnessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StiffnessError::Invalid(m) => write!(f, "invalid structure: {m}"),
            StiffnessError::Mechanism { message, motion } => {
                write!(f, "mechanism: {message}")?;
                if !motion.is_empty() {
                    let parts: Vec<String> = motion
                        .iter()
                        .map(|(n, d, a)| format!("{n}.{d} {a:.3}"))
                        .collect();
                    write!(f, "; free motion: {}", parts.join(", "))?;
                }
                Ok(())
            }
            StiffnessError::IllConditioned { residual } => write!(
                f,
                "ill-conditioned system (relative residual {residual:.2e}); the pose is too \
                 close to a singularity"
            ),
        }
    }
}

impl std::error::Error for StiffnessError {}

/// Result of a solve.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Displacement of each node at its reference point (global axes; m, rad).
    pub displacements: Vec<Vector6<f64>>,
    /// Cut load of each member in its frame (eq. 5.35); `None` in rigid directions.
    pub cut_loads: Vec<[Option<f64>; 6]>,
    /// Number of linear solves made (load iterations).
    pub solves: usize,
    /// Largest relative change of the displacements in the last iteration.
    pub last_change: f64,
    pub residual: f64,
    pub min_pivot: Option<f64>,
    /// Unloaded free motions that were pinned (e.g. a two-force link spinning about its axis).
    pub free_modes: usize,
    /// Independent DOFs after removing base DOFs and rigid directions.
    pub dofs: usize,
    pub method: &'static str,
}

impl Solution {
    /// Translation (m) of the point `p` (global) of node `node` (eq. 5.12).
    pub fn translation_at(&self, s: &Structure, node: usize, p: &Vector3<f64>) -> Vector3<f64> {
        let d = transfer(&(p - s.nodes[node].position)) * self.displacements[node];
        Vector3::new(d[0], d[1], d[2])
    }
}

/// The map from full DOFs (6 per node) to independent DOFs: `x_full = T y`.
#[derive(Debug, Clone)]
pub struct Reduction {
    /// For each full DOF the combination of independent DOFs.
    pub rows: Vec<Vec<(usize, f64)>>,
    pub n: usize,
}

impl Structure {
    /// Checks node indices, positions, frames and element data.
    pub fn validate(&self) -> Result<(), StiffnessError> {
        let bad = |m: String| Err(StiffnessError::Invalid(m));
        for n in &self.nodes {
            if n.position.iter().any(|v| !v.is_finite()) {
                return bad(format!("node '{}': position is not finite", n.name));
            }
        }
        for m in &self.members {
            let (a, b) = m.nodes;
            if a >= self.nodes.len() || b >= self.nodes.len() {
                return bad(format!("element '{}': node index out of range", m.name));
            }
            if a == b {
                return bad(format!(
                    "element '{}': connects node '{}' to itself",
                    m.name, self.nodes[a].name
                ));
            }
            if m.position.iter().any(|v| !v.is_finite()) {
                return bad(format!("element '{}': position is not finite", m.name));
            }
            let r = &m.rotation;
            if (r.transpose() * r - Matrix3::identity()).abs().max() > 1e-6 || r.determinant() < 0.0
            {
                return bad(format!(
                    "element '{}': frame is not a rotation (orthonormal, right-handed)",
                    m.name
                ));
            }
        }
        Ok(())
    }

    fn dof_name(&self, dof: usize) -> (String, &'static str) {
        (self.nodes[dof / 6].name.clone(), DOF_NAMES[dof % 6])
    }

    /// Exact elimination of fixed DOFs and rigid directions (master-slave). Each rigid
    /// direction of a member is the constraint `(B_k dx_k - B_l dx_l)_d = 0`; Gaussian
    /// elimination with full pivoting picks one slave DOF per independent constraint and
    /// expresses it by the remaining DOFs; redundant constraints (closed rigid loops) drop out.
    pub fn reduction(&self) -> Reduction {
        let nf = 6 * self.nodes.len();
        let fixed: Vec<bool> = (0..nf).map(|i| self.nodes[i / 6].fixed[i % 6]).collect();
        // Constraint rows over full DOFs (fixed DOFs dropped: they are zero).
        let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
        for m in &self.members {
            let rigid = m.rigid();
            if !rigid.iter().any(|&r| r) {
                continue;
            }
            let (k, l) = m.nodes;
            let bk = m.b(&self.nodes[k].position);
            let bl = m.b(&self.nodes[l].position);
            for d in 0..6 {
                if !rigid[d] {
                    continue;
                }
                let mut row = Vec::with_capacity(12);
                for j in 0..6 {
                    if !fixed[6 * k + j] && bk[(d, j)] != 0.0 {
                        row.push((6 * k + j, bk[(d, j)]));
                    }
                    if !fixed[6 * l + j] && bl[(d, j)] != 0.0 {
                        row.push((6 * l + j, -bl[(d, j)]));
                    }
                }
                rows.push(row);
            }
        }
        // Dense elimination over the DOFs the constraints touch.
        let mut involved: Vec<usize> = rows.iter().flatten().map(|&(i, _)| i).collect();
        involved.sort_unstable();
        involved.dedup();
        let col_of = |dof: usize| involved.binary_search(&dof).ok();
        let (m, q) = (rows.len(), involved.len());
        let mut c = DMatrix::<f64>::zeros(m, q);
        for (r, row) in rows.iter().enumerate() {
            for &(dof, v) in row {
                if let Some(j) = col_of(dof) {
                    c[(r, j)] += v;
                }
            }
        }
        let row_scale: Vec<f64> = (0..m)
            .map(|r| c.row(r).amax().max(f64::MIN_POSITIVE))
            .collect();
        for r in 0..m {
            let s = row_scale[r];
            c.row_mut(r).scale_mut(1.0 / s);
        }
        let mut pivots: Vec<(usize, usize)> = Vec::new(); // (row, column)
        let mut used_row = vec![false; m];
        let mut used_col = vec![false; q];
        loop {
            let mut best = (0.0, 0, 0);
            for r in (0..m).filter(|&r| !used_row[r]) {
                for j in (0..q).filter(|&j| !used_col[j]) {
                    if c[(r, j)].abs() > best.0 {
                        best = (c[(r, j)].abs(), r, j);
                    }
                }
            }
            if best.0 < 1e-10 {
                break; // the remaining constraints are redundant
            }
            let (_, pr, pc) = best;
            let pv = c[(pr, pc)];
            c.row_mut(pr).scale_mut(1.0 / pv);
            for r in 0..m {
                if r != pr {
                    let f = c[(r, pc)];
                    if f != 0.0 {
                        for j in 0..q {
                            let v = c[(pr, j)];
                            c[(r, j)] -= f * v;
                        }
                    }
                }
            }
            used_row[pr] = true;
            used_col[pc] = true;
            pivots.push((pr, pc));
        }
        let slave: Vec<Option<usize>> = {
            let mut s = vec![None; nf];
            for &(r, j) in &pivots {
                s[involved[j]] = Some(r);
            }
            s
        };
        // Independent DOFs: neither fixed nor slave.
        let mut index = vec![usize::MAX; nf];
        let mut n = 0;
        for i in 0..nf {
            if !fixed[i] && slave[i].is_none() {
                index[i] = n;
                n += 1;
            }
        }
        let rows_out = (0..nf)
            .map(|i| {
                if fixed[i] {
                    Vec::new()
                } else if let Some(r) = slave[i] {
                    // x_s = - sum_j c[r, j] x_j over the non-pivot columns (reduced form).
                    (0..q)
                        .filter(|&j| !used_col[j] && c[(r, j)].abs() > 1e-14)
                        .map(|j| (index[involved[j]], -c[(r, j)]))
                        .collect()
                } else {
                    vec![(index[i], 1.0)]
                }
            })
            .collect();
        Reduction { rows: rows_out, n }
    }

    /// Generalised load vector of the full DOFs (eq. 5.7, 5.17): a force at point P acting on
    /// node k is `V_{P,k}^T [F; 0]` at the node's reference point.
    pub fn load_vector(&self, loads: &[NodeLoad]) -> Result<DVector<f64>, StiffnessError> {
        let mut f = DVector::zeros(6 * self.nodes.len());
        for l in loads {
            if l.node >= self.nodes.len() {
                return Err(StiffnessError::Invalid(format!(
                    "load on node index {} out of range",
                    l.node
                )));
            }
            if l.force
                .iter()
                .chain(l.moment.iter())
                .any(|v| !v.is_finite())
            {
                return Err(StiffnessError::Invalid(format!(
                    "load on node '{}' is not finite",
                    self.nodes[l.node].name
                )));
            }
            let r = l
                .point
                .map_or(Vector3::zeros(), |p| p - self.nodes[l.node].position);
            let m = l.moment + r.cross(&l.force);
            for i in 0..3 {
                f[6 * l.node + i] += l.force[i];
                f[6 * l.node + 3 + i] += m[i];
            }
        }
        Ok(f)
    }

    /// Solves the structure for the loads (fig. 5-9): local matrices, generalisation,
    /// assembly, solve, cut loads, and again for load dependent elements.
    pub fn solve(
        &self,
        loads: &[NodeLoad],
        opts: &SolveOptions,
    ) -> Result<Solution, StiffnessError> {
        self.validate()?;
        let red = self.reduction();
        let f_full = self.load_vector(loads)?;
        let iterate = self.members.iter().any(|m| m.element.is_load_dependent());
        let bs: Vec<(Matrix6<f64>, Matrix6<f64>)> = self
            .members
            .iter()
            .map(|m| {
                (
                    m.b(&self.nodes[m.nodes.0].position),
                    m.b(&self.nodes[m.nodes.1].position),
                )
            })
            .collect();
        let rigid: Vec<[bool; 6]> = self.members.iter().map(|m| m.rigid()).collect();
        let mut cut: Option<Vec<Vector6<f64>>> = None;
        let mut ke_cache = vec![None; self.members.len()];
        let mut prev: Option<DVector<f64>> = None;
        let mut solves = 0;
        let mut last_change = f64::NAN;
        let mut stats;
        loop {
            let locals: Vec<Matrix6<f64>> = self
                .members
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    let mut k = m.element.local_stiffness(cut.as_ref().map(|c| &c[i]));
                    for d in 0..6 {
                        if rigid[i][d] {
                            k.row_mut(d).fill(0.0);
                            k.column_mut(d).fill(0.0);
                        }
                    }
                    k
                })
                .collect();
            if let Some((i, _)) = locals
                .iter()
                .enumerate()
                .find(|(_, k)| k.iter().any(|v| !v.is_finite()))
            {
                return Err(StiffnessError::Invalid(format!(
                    "element '{}': stiffness is not finite",
                    self.members[i].name
                )));
            }
            let (x_full, lin) =
                self.solve_linear(&red, &bs, &locals, &f_full, opts, &mut ke_cache)?;
            solves += 1;
            stats = (lin.residual, lin.min_pivot, lin.free_modes, lin.method);
            // Cut loads (eq. 5.35, 5.36).
            let c: Vec<Vector6<f64>> = self
                .members
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    let (k, l) = m.nodes;
                    let u = bs[i].0 * x_full.fixed_rows::<6>(6 * k)
                        - bs[i].1 * x_full.fixed_rows::<6>(6 * l);
                    locals[i] * u
                })
                .collect();
            if let Some(p) = &prev {
                let scale = x_full.amax().max(f64::MIN_POSITIVE);
                last_change = (&x_full - p).amax() / scale;
            }
            let done = !iterate
                || solves >= opts.max_solves
                || (prev.is_some() && last_change <= opts.tolerance);
            prev = Some(x_full);
            cut = Some(c);
            if done {
                break;
            }
        }
        let x_full = prev.expect("at least one solve");
        let cut = cut.expect("at least one solve");
        let (residual, min_pivot, free_modes, method) = stats;
        Ok(Solution {
            displacements: (0..self.nodes.len())
                .map(|n| x_full.fixed_rows::<6>(6 * n).into_owned())
                .collect(),
            cut_loads: cut
                .iter()
                .zip(&rigid)
                .map(|(c, r)| std::array::from_fn(|d| (!r[d]).then_some(c[d])))
                .collect(),
            solves,
            last_change: if iterate { last_change } else { 0.0 },
            residual,
            min_pivot,
            free_modes,
            dofs: red.n,
            method,
        })
    }

    /// Generalised element stiffness matrix `0K_mi,0` (eq. 5.22) of member `i` for the first
    /// iteration, at the reference point of its first node (the origin O when the node is at
    /// O, the thesis' choice).
    pub fn generalised_matrix(&self, i: usize) -> Matrix6<f64> {
        let m = &self.members[i];
        let b = m.b(&self.nodes[m.nodes.0].position);
        b.transpose() * m.element.local_stiffness(None) * b
    }

    /// The structure matrix over all nodes (6 per node, nothing removed) by superposition
    /// (eq. 5.31) for the first iteration; rigid directions count as zero here.
    pub fn full_matrix(&self) -> DMatrix<f64> {
        let n = 6 * self.nodes.len();
        let mut k = DMatrix::zeros(n, n);
        for m in &self.members {
            let (a, c) = m.nodes;
            let bk = m.b(&self.nodes[a].position);
            let bl = m.b(&self.nodes[c].position);
            let mut kl = m.element.local_stiffness(None);
            let rigid = m.rigid();
            for d in 0..6 {
                if rigid[d] {
                    kl.row_mut(d).fill(0.0);
                    kl.column_mut(d).fill(0.0);
                }
            }
            let blocks = [
                (a, a, bk.transpose() * kl * bk),
                (a, c, -(bk.transpose() * kl * bl)),
                (c, a, -(bl.transpose() * kl * bk)),
                (c, c, bl.transpose() * kl * bl),
            ];
            for (r, s, b) in blocks {
                let mut v = k.view_mut((6 * r, 6 * s), (6, 6));
                v += b;
            }
        }
        k
    }

    /// One linear solve of the assembled, reduced system; returns the full displacements.
    fn solve_linear(
        &self,
        red: &Reduction,
        bs: &[(Matrix6<f64>, Matrix6<f64>)],
        locals: &[Matrix6<f64>],
        f_full: &DVector<f64>,
        opts: &SolveOptions,
        ke_cache: &mut [Option<nalgebra::SMatrix<f64, 12, 12>>],
    ) -> Result<(DVector<f64>, solver::LinearSolution), StiffnessError> {
        let n = red.n;
        if n == 0 {
            let lin = solver::LinearSolution {
                x: DVector::zeros(0),
                residual: 0.0,
                min_pivot: None,
                free_modes: 0,
                method: "none (no free DOF)",
            };
            return Ok((DVector::zeros(f_full.len()), lin));
        }
        // Reduced load f_r = T^T f.
        let mut fr = DVector::<f64>::zeros(n);
        for (i, row) in red.rows.iter().enumerate() {
            if f_full[i] != 0.0 {
                for &(j, c) in row {
                    fr[j] += c * f_full[i];
                }
            }
        }
        let mut symmetric = true;
        let sparse = n >= opts.sparse_from;
        // Dense: column-major n x n (symmetric, so rows read the same).
        let mut dense = if sparse { Vec::new() } else { vec![0.0; n * n] };
        let mut triplets: Vec<(usize, usize, f64)> = Vec::new();
        for (i, m) in self.members.iter().enumerate() {
            let k = &locals[i];
            if k.iter().all(|&v| v == 0.0) {
                continue;
            }
            if (k - k.transpose()).amax() > 1e-12 * k.amax() {
                symmetric = false;
            }
            // Generalised 12 x 12 matrix (eq. 5.22, 5.31): [B_k, -B_l]^T K [B_k, -B_l]; an
            // element whose stiffness does not depend on the load keeps it across iterations.
            let ke = match &ke_cache[i] {
                Some(ke) if !m.element.is_load_dependent() => *ke,
                _ => {
                    let (bk, bl) = &bs[i];
                    let mut b = nalgebra::SMatrix::<f64, 6, 12>::zeros();
                    b.fixed_view_mut::<6, 6>(0, 0).copy_from(bk);
                    b.fixed_view_mut::<6, 6>(0, 6).copy_from(&(-bl));
                    let diagonal = (0..6).all(|r| (0..6).all(|c| r == c || k[(r, c)] == 0.0));
                    let ke = if diagonal {
                        // Diagonal (every catalog element): (B^T K) B with K's diagonal.
                        let mut bt_k = b.transpose();
                        for d in 0..6 {
                            bt_k.column_mut(d).scale_mut(k[(d, d)]);
                        }
                        bt_k * b
                    } else {
                        b.transpose() * k * b
                    };
                    ke_cache[i] = Some(ke);
                    ke
                }
            };
            let (a, c) = m.nodes;
            let dof = |e: usize| if e < 6 { 6 * a + e } else { 6 * c + e - 6 };
            let rows: [&[(usize, f64)]; 12] = std::array::from_fn(|e| red.rows[dof(e)].as_slice());
            // Most DOFs are independent (x = y_j): scatter directly (1 * v * 1 = v exactly).
            let direct: Option<[usize; 12]> = (!sparse)
                .then(|| {
                    let mut idx = [usize::MAX; 12];
                    for e in 0..12 {
                        match rows[e] {
                            [] => {}
                            [(j, c)] if *c == 1.0 => idx[e] = *j,
                            _ => return None,
                        }
                    }
                    Some(idx)
                })
                .flatten();
            if let Some(idx) = direct {
                for r in 0..12 {
                    if idx[r] == usize::MAX {
                        continue;
                    }
                    for s in 0..12 {
                        let v = ke[(r, s)];
                        if v != 0.0 && idx[s] != usize::MAX {
                            dense[idx[s] * n + idx[r]] += v;
                        }
                    }
                }
                continue;
            }
            for r in 0..12 {
                let tr = rows[r];
                if tr.is_empty() {
                    continue;
                }
                for s in 0..12 {
                    let v = ke[(r, s)];
                    if v == 0.0 {
                        continue;
                    }
                    for &(jr, cr) in tr {
                        for &(js, cs) in rows[s] {
                            if sparse {
                                triplets.push((jr, js, cr * v * cs));
                            } else {
                                dense[js * n + jr] += cr * v * cs;
                            }
                        }
                    }
                }
            }
        }
        // DOFs without any stiffness: unloaded ones are free and pinned, loaded ones are a
        // mechanism.
        let mut diag = vec![0.0; n];
        if sparse {
            for &(r, c, v) in &triplets {
                if r == c {
                    diag[r] += v;
                }
            }
        } else {
            for (i, d) in diag.iter_mut().enumerate() {
                *d = dense[i * n + i];
            }
        }
        let dmax = diag.iter().cloned().fold(0.0, f64::max);
        let empty: Vec<bool> = diag.iter().map(|&d| d <= 1e-300 + 1e-15 * dmax).collect();
        let fmax = fr.amax();
        if let Some(j) = (0..n).find(|&j| empty[j] && fr[j].abs() > 1e-12 * fmax.max(1e-300)) {
            let mode = DVector::from_fn(n, |i, _| if i == j { 1.0 } else { 0.0 });
            return Err(self.mechanism(red, &mode, "a loaded DOF has no stiffness"));
        }
        let n_empty = empty.iter().filter(|&&e| e).count();
        // Compact the matrix without the empty DOFs.
        let keep: Vec<usize> = (0..n).filter(|&j| !empty[j]).collect();
        let mut pos = vec![usize::MAX; n];
        for (p, &j) in keep.iter().enumerate() {
            pos[j] = p;
        }
        let result = if sparse {
            let fk = DVector::from_fn(keep.len(), |p, _| fr[keep[p]]);
            let t: Vec<(usize, usize, f64)> = triplets
                .into_iter()
                .filter(|&(r, c, _)| !empty[r] && !empty[c])
                .map(|(r, c, v)| (pos[r], pos[c], v))
                .collect();
            solver::solve_sparse(keep.len(), &t, &fk, symmetric, opts.residual_tolerance)
        } else {
            let fk: Vec<f64> = keep.iter().map(|&j| fr[j]).collect();
            solver::solve_dense_indexed(&dense, n, &keep, &fk, symmetric, opts.residual_tolerance)
        };
        let mut lin = match result {
            Ok(l) => l,
            Err(solver::LinearError::IllConditioned { residual }) => {
                return Err(StiffnessError::IllConditioned { residual })
            }
            Err(solver::LinearError::Mechanism { mode }) => {
                let full_mode = mode.map(|m| {
                    let mut v = DVector::zeros(n);
                    for (p, &j) in keep.iter().enumerate() {
                        v[j] = m[p];
                    }
                    v
                });
                return Err(match full_mode {
                    Some(v) => self.mechanism(red, &v, "the load excites a free motion"),
                    None => StiffnessError::Mechanism {
                        message: "the structure matrix is singular".into(),
                        motion: Vec::new(),
                    },
                });
            }
        };
        lin.free_modes += n_empty;
        let mut y = DVector::zeros(n);
        for (p, &j) in keep.iter().enumerate() {
            y[j] = lin.x[p];
        }
        Ok((red.expand(&y), lin))
    }

    fn mechanism(&self, red: &Reduction, mode: &DVector<f64>, why: &str) -> StiffnessError {
        let full = red.expand(mode);
        let amax = full.amax().max(f64::MIN_POSITIVE);
        let mut parts: Vec<(usize, f64)> = full
            .iter()
            .enumerate()
            .filter(|(_, v)| v.abs() > 1e-6 * amax)
            .map(|(i, v)| (i, v / amax))
            .collect();
        parts.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        parts.truncate(12);
        StiffnessError::Mechanism {
            message: why.to_string(),
            motion: parts
                .into_iter()
                .map(|(i, v)| {
                    let (n, d) = self.dof_name(i);
                    (n, d, v)
                })
                .collect(),
        }
    }
}

impl Reduction {
    /// Full displacements from the independent ones.
    pub fn expand(&self, y: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(self.rows.len(), |i, _| {
            self.rows[i].iter().map(|&(j, c)| c * y[j]).sum()
        })
    }
}
