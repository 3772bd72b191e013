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
mod error;
pub mod gravity;
pub mod level3;
pub mod solver;
pub mod spec;
pub mod studies;
pub mod verification;

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

pub use elements::Element;
pub use error::StiffnessError;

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
        // R^T V_P in blocks: [[R^T, -R^T [r]x], [0, R^T]] (eq. 5.4, 5.9), without the 6 x 6
        // product.
        let rt = self.rotation.transpose();
        let mut b = Matrix6::zeros();
        b.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
        b.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
        b.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-(rt * skew(&(self.position - node_position)))));
        b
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

/// The map from full DOFs (6 per node) to independent DOFs: `x_full = T y`, stored by rows
/// (a fixed DOF has an empty row, an independent one `[(j, 1)]`, a slave its combination).
#[derive(Debug, Clone)]
pub struct Reduction {
    rows: SparseRows,
    /// Number of independent DOFs.
    pub n: usize,
}

/// Sparse rows in one buffer: row `r` is `entries[start[r]..start[r + 1]]`.
#[derive(Debug, Clone, Default)]
struct SparseRows {
    start: Vec<usize>,
    entries: Vec<(usize, f64)>,
}

impl SparseRows {
    fn with_capacity(rows: usize, entries: usize) -> Self {
        let mut start = Vec::with_capacity(rows + 1);
        start.push(0);
        SparseRows {
            start,
            entries: Vec::with_capacity(entries),
        }
    }
    fn row(&self, r: usize) -> &[(usize, f64)] {
        &self.entries[self.start[r]..self.start[r + 1]]
    }
    fn end_row(&mut self) {
        self.start.push(self.entries.len());
    }
    fn len(&self) -> usize {
        self.start.len() - 1
    }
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
    /// The nodes in reverse Cuthill-McKee order, the classic profile reduction for a skyline
    /// solver: breadth first from a node of lowest degree (members at it), the neighbours of
    /// each node in order of increasing degree, the whole order reversed. For the PARAGRIP arm
    /// it cuts the profile of the structure matrix from 972 to 786 entries and the
    /// factorisation's products from 8,112 to 5,199.
    fn profile_order(&self) -> Vec<usize> {
        let nn = self.nodes.len();
        // The members at each node (compressed rows).
        let mut start = vec![0usize; nn + 1];
        for m in &self.members {
            start[m.nodes.0 + 1] += 1;
            start[m.nodes.1 + 1] += 1;
        }
        for v in 0..nn {
            start[v + 1] += start[v];
        }
        let mut fill = start.clone();
        let mut neighbours = vec![0usize; start[nn]];
        for m in &self.members {
            let (k, l) = m.nodes;
            neighbours[fill[k]] = l;
            fill[k] += 1;
            neighbours[fill[l]] = k;
            fill[l] += 1;
        }
        let degree = |v: usize| start[v + 1] - start[v];
        let mut by_degree: Vec<usize> = (0..nn).collect();
        by_degree.sort_by_key(|&v| (degree(v), v));
        let mut seen = vec![false; nn];
        let mut order = Vec::with_capacity(nn);
        for &root in &by_degree {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            order.push(root);
            let mut head = order.len() - 1;
            while head < order.len() {
                let v = order[head];
                head += 1;
                let from = order.len();
                for &u in &neighbours[start[v]..start[v + 1]] {
                    if !seen[u] {
                        seen[u] = true;
                        order.push(u);
                    }
                }
                order[from..].sort_by_key(|&u| (degree(u), u));
            }
        }
        order.reverse();
        order
    }

    pub fn reduction(&self) -> Reduction {
        let nf = 6 * self.nodes.len();
        let fixed: Vec<bool> = (0..nf).map(|i| self.nodes[i / 6].fixed[i % 6]).collect();
        // Constraint rows over full DOFs (fixed DOFs dropped: they are zero).
        let mut rows = SparseRows::with_capacity(6 * self.members.len(), 72);
        for m in &self.members {
            let rigid = m.rigid();
            if !rigid.iter().any(|&r| r) {
                continue;
            }
            let (k, l) = m.nodes;
            let bk = m.b(&self.nodes[k].position);
            let bl = m.b(&self.nodes[l].position);
            for d in (0..6).filter(|&d| rigid[d]) {
                for j in 0..6 {
                    if !fixed[6 * k + j] && bk[(d, j)] != 0.0 {
                        rows.entries.push((6 * k + j, bk[(d, j)]));
                    }
                    if !fixed[6 * l + j] && bl[(d, j)] != 0.0 {
                        rows.entries.push((6 * l + j, -bl[(d, j)]));
                    }
                }
                rows.end_row();
            }
        }
        // Dense elimination over the DOFs the constraints touch: `c` is m x q, row-major.
        let mut involved: Vec<usize> = rows.entries.iter().map(|&(i, _)| i).collect();
        involved.sort_unstable();
        involved.dedup();
        let (m, q) = (rows.len(), involved.len());
        let mut col_of = vec![usize::MAX; nf];
        for (j, &dof) in involved.iter().enumerate() {
            col_of[dof] = j;
        }
        let mut c = vec![0.0; m * q];
        for r in 0..m {
            for &(dof, v) in rows.row(r) {
                c[r * q + col_of[dof]] += v;
            }
            // Row scaling: each constraint is compared with the others at unit size.
            let row = &mut c[r * q..(r + 1) * q];
            let s = row.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if s > 0.0 {
                row.iter_mut().for_each(|v| *v /= s);
            }
        }
        let mut used_row = vec![false; m];
        let mut used_col = vec![false; q];
        let mut slave_row = vec![usize::MAX; q];
        let mut pivot_row = vec![0.0; q];
        loop {
            let mut best = (0.0, 0, 0);
            for r in (0..m).filter(|&r| !used_row[r]) {
                for (j, &v) in c[r * q..(r + 1) * q].iter().enumerate() {
                    if v.abs() > best.0 && !used_col[j] {
                        best = (v.abs(), r, j);
                    }
                }
            }
            if best.0 < 1e-10 {
                break; // the remaining constraints are redundant
            }
            let (_, pr, pc) = best;
            let pv = c[pr * q + pc];
            c[pr * q..(pr + 1) * q].iter_mut().for_each(|v| *v /= pv);
            pivot_row.copy_from_slice(&c[pr * q..(pr + 1) * q]);
            for r in (0..m).filter(|&r| r != pr) {
                let row = &mut c[r * q..(r + 1) * q];
                let f = row[pc];
                if f != 0.0 {
                    for (v, &p) in row.iter_mut().zip(&pivot_row) {
                        *v -= f * p;
                    }
                }
            }
            used_row[pr] = true;
            used_col[pc] = true;
            slave_row[pc] = pr;
        }
        // Independent DOFs: neither fixed nor slave.
        let is_slave = |i: usize| col_of[i] != usize::MAX && slave_row[col_of[i]] != usize::MAX;
        // Numbered node by node in the order of a small profile (the skyline factorisation's
        // work grows with it; the sparse solver orders its own).
        let mut index = vec![usize::MAX; nf];
        let mut n = 0;
        for node in self.profile_order() {
            for i in 6 * node..6 * node + 6 {
                if !fixed[i] && !is_slave(i) {
                    index[i] = n;
                    n += 1;
                }
            }
        }
        let mut out = SparseRows::with_capacity(nf, nf + 4 * m);
        for i in 0..nf {
            if fixed[i] {
            } else if is_slave(i) {
                // x_s = - sum_j c[r, j] x_j over the non-pivot columns (reduced form).
                let r = slave_row[col_of[i]];
                for j in (0..q).filter(|&j| !used_col[j]) {
                    let v = c[r * q + j];
                    if v.abs() > 1e-14 {
                        out.entries.push((index[involved[j]], -v));
                    }
                }
            } else {
                out.entries.push((index[i], 1.0));
            }
            out.end_row();
        }
        Reduction { rows: out, n }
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
            if f.rows(6 * l.node, 6).iter().any(|v: &f64| !v.is_finite()) {
                return Err(StiffnessError::Invalid(format!(
                    "load on node '{}' is too large: its resultant (or its moment about the \
                     node) is not finite",
                    self.nodes[l.node].name
                )));
            }
        }
        Ok(f)
    }

    /// Solves the structure for the loads (fig. 5-9): local matrices, generalisation,
    /// assembly, solve, cut loads, and again for load dependent elements.
    ///
    /// The generalisation and the reduction are combined once per solve: a member's
    /// `[B_k, -B_l]` (eq. 5.13, 5.19) taken through the reduction `T` gives `G`, the member's
    /// relative displacement per independent DOF it depends on. The member's share of the
    /// reduced structure matrix `T^T K T` (eq. 5.22, 5.31) is then `G^T k G` over those few
    /// DOFs, and its cut load (eq. 5.35) is `k (G y)`. Members whose stiffness does not depend on the load are
    /// assembled once; each iteration adds only the load dependent ones.
    pub fn solve(
        &self,
        loads: &[NodeLoad],
        opts: &SolveOptions,
    ) -> Result<Solution, StiffnessError> {
        self.validate()?;
        let red = self.reduction();
        let f_full = self.load_vector(loads)?;
        let rigid: Vec<[bool; 6]> = self.members.iter().map(|m| m.rigid()).collect();
        let maps = self.member_maps(&red, &rigid);
        let sparse = red.n >= opts.sparse_from;
        let fr = red.reduce_load(&f_full);
        let load_dependent: Vec<bool> = self
            .members
            .iter()
            .map(|m| m.element.is_load_dependent())
            .collect();
        let iterate = load_dependent.iter().any(|&d| d);
        let local = |i: usize, cut: Option<&Vector6<f64>>| {
            let mut k = self.members[i].element.local_stiffness(cut);
            for d in 0..6 {
                if rigid[i][d] {
                    k.row_mut(d).fill(0.0);
                    k.column_mut(d).fill(0.0);
                }
            }
            if k.iter().any(|v| !v.is_finite()) {
                return Err(StiffnessError::Invalid(format!(
                    "element '{}': stiffness is not finite",
                    self.members[i].name
                )));
            }
            Ok(k)
        };
        let symmetric = |k: &Matrix6<f64>| {
            let (mut asym, mut amax) = (0.0f64, 0.0f64);
            for c in 0..6 {
                for r in 0..6 {
                    amax = amax.max(k[(r, c)].abs());
                    if r > c {
                        asym = asym.max((k[(r, c)] - k[(c, r)]).abs());
                    }
                }
            }
            asym <= 1e-12 * amax
        };
        // The load independent part of the structure matrix.
        let mut locals = vec![Matrix6::zeros(); self.members.len()];
        let mut base_symmetric = true;
        for i in (0..self.members.len()).filter(|&i| !load_dependent[i]) {
            locals[i] = local(i, None)?;
            base_symmetric &= symmetric(&locals[i]);
        }
        let profile = (!sparse).then(|| envelope(&maps, red.n));
        let mut base = Assembly::new(red.n, sparse, base_symmetric, profile.as_ref());
        for i in (0..self.members.len()).filter(|&i| !load_dependent[i]) {
            base.add_member(&maps, i, &locals[i]);
        }
        let mut cut: Option<Vec<Vector6<f64>>> = None;
        let mut prev: Option<DVector<f64>> = None;
        let mut solves = 0;
        let mut last_change = f64::NAN;
        let mut stats;
        loop {
            let mut is_symmetric = base_symmetric;
            for i in (0..self.members.len()).filter(|&i| load_dependent[i]) {
                locals[i] = local(i, cut.as_ref().map(|c| &c[i]))?;
                is_symmetric &= symmetric(&locals[i]);
            }
            let mut assembly = if is_symmetric || !base_symmetric {
                base.clone()
            } else {
                // A load dependent element turned non-symmetric: the base's skyline (its upper
                // triangle) no longer suffices, assemble everything in full.
                let mut full = Assembly::new(red.n, sparse, false, None);
                for i in (0..self.members.len()).filter(|&i| !load_dependent[i]) {
                    full.add_member(&maps, i, &locals[i]);
                }
                full
            };
            for i in (0..self.members.len()).filter(|&i| load_dependent[i]) {
                assembly.add_member(&maps, i, &locals[i]);
            }
            let (y, lin) = self.solve_assembled(&red, assembly, &fr, is_symmetric, opts)?;
            solves += 1;
            stats = (lin.residual, lin.min_pivot, lin.free_modes, lin.method);
            // Cut loads (eq. 5.35, 5.36): K u with the relative displacement u = G y.
            let c: Vec<Vector6<f64>> = (0..self.members.len())
                .map(|i| locals[i] * maps.relative_displacement(i, &y))
                .collect();
            let x_full = red.expand(&y);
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

    /// For each member, the independent DOFs its relative displacement depends on and the
    /// map `G` from them: row `d` of `G` is `g_d`, row `d` of `[B_k, -B_l]` through the
    /// reduction (eq. 5.13, 5.22); rigid directions have zero rows.
    fn member_maps(&self, red: &Reduction, rigid: &[[bool; 6]]) -> MemberMaps {
        let mut maps = MemberMaps {
            start: Vec::with_capacity(self.members.len() + 1),
            dofs: Vec::with_capacity(12 * self.members.len()),
            g: Vec::with_capacity(12 * self.members.len()),
        };
        maps.start.push(0);
        // G's columns by independent DOF while one member is assembled, and those it touched.
        let mut acc = vec![Vector6::<f64>::zeros(); red.n];
        let mut seen = vec![false; red.n];
        for (i, m) in self.members.iter().enumerate() {
            let (k, l) = m.nodes;
            let from = maps.dofs.len();
            for (node, b, sign) in [
                (k, m.b(&self.nodes[k].position), 1.0),
                (l, m.b(&self.nodes[l].position), -1.0),
            ] {
                for d in (0..6).filter(|&d| !rigid[i][d]) {
                    for e in 0..6 {
                        let v = sign * b[(d, e)];
                        if v == 0.0 {
                            continue;
                        }
                        for &(j, t) in red.rows.row(6 * node + e) {
                            if !seen[j] {
                                seen[j] = true;
                                maps.dofs.push(j);
                            }
                            acc[j][d] += v * t;
                        }
                    }
                }
            }
            maps.dofs[from..].sort_unstable();
            for &j in &maps.dofs[from..] {
                maps.g.push(acc[j]);
                acc[j] = Vector6::zeros();
                seen[j] = false;
            }
            maps.start.push(maps.dofs.len());
        }
        maps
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

    /// One linear solve of the assembled, reduced system; returns the independent
    /// displacements.
    fn solve_assembled(
        &self,
        red: &Reduction,
        assembly: Assembly,
        fr: &DVector<f64>,
        symmetric: bool,
        opts: &SolveOptions,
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
            return Ok((DVector::zeros(0), lin));
        }
        // DOFs without any stiffness: unloaded ones are free and pinned, loaded ones are a
        // mechanism.
        let diag: Vec<f64> = match &assembly {
            Assembly::Dense { a, .. } => (0..n).map(|i| a[i * n + i]).collect(),
            Assembly::Skyline(a) => (0..n).map(|i| a.diagonal(i)).collect(),
            Assembly::Triplets(t) => {
                let mut diag = vec![0.0; n];
                for &(r, c, v) in t {
                    if r == c {
                        diag[r] += v;
                    }
                }
                diag
            }
        };
        // (A negative diagonal is not empty: an indefinite matrix, solved by LU.)
        let dmax = diag.iter().fold(0.0f64, |a, d| a.max(d.abs()));
        let empty: Vec<bool> = diag
            .iter()
            .map(|&d| d.abs() <= 1e-300 + 1e-15 * dmax)
            .collect();
        let fmax = fr.amax();
        if let Some(j) = (0..n).find(|&j| empty[j] && fr[j].abs() > 1e-12 * fmax.max(1e-300)) {
            let mode = DVector::from_fn(n, |i, _| if i == j { 1.0 } else { 0.0 });
            return Err(self.mechanism(red, &mode, "a loaded DOF has no stiffness"));
        }
        let mut n_empty = 0;
        let mut keep: Vec<usize> = (0..n).collect();
        let result = match assembly {
            Assembly::Skyline(mut a) => {
                // Nearly empty DOFs are removed by clearing their row and column; the
                // factorisation pins them (and counts them) as it pins the exactly empty ones.
                for j in (0..n).filter(|&j| empty[j] && diag[j] != 0.0) {
                    a.clear(j);
                }
                solver::solve_skyline(&a, fr.as_slice(), opts.residual_tolerance)
            }
            Assembly::Dense { a, .. } => {
                keep.retain(|&j| !empty[j]);
                n_empty = n - keep.len();
                let fk: Vec<f64> = keep.iter().map(|&j| fr[j]).collect();
                solver::solve_dense_indexed(&a, n, &keep, &fk, opts.residual_tolerance)
            }
            Assembly::Triplets(triplets) => {
                keep.retain(|&j| !empty[j]);
                n_empty = n - keep.len();
                let mut pos = vec![usize::MAX; n];
                for (p, &j) in keep.iter().enumerate() {
                    pos[j] = p;
                }
                let fk = DVector::from_fn(keep.len(), |p, _| fr[keep[p]]);
                let t: Vec<(usize, usize, f64)> = triplets
                    .into_iter()
                    .filter(|&(r, c, _)| !empty[r] && !empty[c])
                    .map(|(r, c, v)| (pos[r], pos[c], v))
                    .collect();
                solver::solve_sparse(keep.len(), &t, &fk, symmetric, opts.residual_tolerance)
            }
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
        Ok((y, lin))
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
            self.rows.row(i).iter().map(|&(j, c)| c * y[j]).sum()
        })
    }

    /// Reduced load `T^T f`.
    pub fn reduce_load(&self, f_full: &DVector<f64>) -> DVector<f64> {
        let mut fr = DVector::<f64>::zeros(self.n);
        for i in 0..self.rows.len() {
            if f_full[i] != 0.0 {
                for &(j, c) in self.rows.row(i) {
                    fr[j] += c * f_full[i];
                }
            }
        }
        fr
    }
}

/// The reduced structure matrix being assembled: in skyline storage (the upper triangle
/// within the profile of [`envelope`]) while every element is symmetric, dense column-major
/// when one is not, or triplets for the sparse solver (duplicates are summed by it).
#[derive(Debug, Clone)]
enum Assembly {
    Dense { a: Vec<f64>, n: usize },
    Skyline(solver::Skyline),
    Triplets(Vec<(usize, usize, f64)>),
}

/// The profile of the structure matrix: for each independent DOF the lowest DOF coupled to it
/// by a member, the first row of its column that can be non-zero (the factor does not fill
/// beyond it).
fn envelope(maps: &MemberMaps, n: usize) -> Vec<usize> {
    let mut first: Vec<usize> = (0..n).collect();
    for i in 0..maps.len() {
        // The DOFs of member i, sorted: the first is the lowest.
        let dofs = maps.dofs(i);
        if let Some(&low) = dofs.first() {
            for &j in dofs {
                first[j] = first[j].min(low);
            }
        }
    }
    first
}

/// What [`Structure::member_maps`] gives: member `i`'s independent DOFs `dofs(i)` (sorted)
/// and its map `G`, one column per DOF.
#[derive(Debug, Clone)]
struct MemberMaps {
    start: Vec<usize>,
    dofs: Vec<usize>,
    g: Vec<Vector6<f64>>,
}

impl MemberMaps {
    fn len(&self) -> usize {
        self.start.len() - 1
    }

    fn dofs(&self, i: usize) -> &[usize] {
        &self.dofs[self.start[i]..self.start[i + 1]]
    }

    fn g(&self, i: usize) -> &[Vector6<f64>] {
        &self.g[self.start[i]..self.start[i + 1]]
    }

    /// The member's relative displacement `G y` (eq. 5.35) from the independent ones.
    fn relative_displacement(&self, i: usize, y: &DVector<f64>) -> Vector6<f64> {
        self.g(i)
            .iter()
            .zip(self.dofs(i))
            .fold(Vector6::zeros(), |u, (g, &j)| u + g * y[j])
    }
}

impl Assembly {
    fn new(n: usize, sparse: bool, symmetric: bool, profile: Option<&Vec<usize>>) -> Self {
        match profile {
            _ if sparse => Assembly::Triplets(Vec::new()),
            Some(first) if symmetric => Assembly::Skyline(solver::Skyline::zeros(first.clone())),
            _ => Assembly::Dense {
                a: vec![0.0; n * n],
                n,
            },
        }
    }

    /// Adds member `i`'s `G^T k G` (eq. 5.22, 5.31 in independent DOFs), over the member's
    /// few DOFs: entry (a, b) is `g_a . (k g_b)` for the columns `g_a`, `g_b` of `G`.
    fn add_member(&mut self, maps: &MemberMaps, i: usize, k: &Matrix6<f64>) {
        let dofs = maps.dofs(i);
        let g = maps.g(i);
        match self {
            Assembly::Skyline(sky) => {
                // The upper triangle: dofs are sorted, so a <= b is row <= column.
                for (b, (&c, gb)) in dofs.iter().zip(g).enumerate() {
                    let kgb = k * gb;
                    let (first, col) = sky.column_mut(c);
                    for (&r, ga) in dofs[..=b].iter().zip(g) {
                        col[r - first] += ga.dot(&kgb);
                    }
                }
            }
            Assembly::Dense { a: dense, n } => {
                for (&c, gb) in dofs.iter().zip(g) {
                    let kgb = k * gb;
                    let col = &mut dense[c * *n..(c + 1) * *n];
                    for (&r, ga) in dofs.iter().zip(g) {
                        col[r] += ga.dot(&kgb);
                    }
                }
            }
            Assembly::Triplets(t) => {
                for (&c, gb) in dofs.iter().zip(g) {
                    let kgb = k * gb;
                    for (&r, ga) in dofs.iter().zip(g) {
                        let v = ga.dot(&kgb);
                        if v != 0.0 {
                            t.push((r, c, v));
                        }
                    }
                }
            }
        }
    }
}
