//! Linear solvers for the structure equation `K dx = f` (eq. 5.2).
//!
//! - Dense (below [`super::SolveOptions::sparse_from`] DOF): a Cholesky of the Jacobi scaled
//!   matrix in skyline (profile) storage. When a pivot is (nearly) zero, the semidefinite
//!   factorisation finds each zero energy mode, checks that the load does no work on it (then
//!   the mode is an unloaded free motion, e.g. a two-force link spinning about its own axis,
//!   and it is pinned) or reports the mechanism with its free motion. An indefinite or
//!   non-symmetric matrix (a user element) goes to nalgebra's LU.
//! - Sparse: faer's supernodal Cholesky with its fill-reducing (AMD) ordering, sparse LU for a
//!   non-symmetric matrix.
//!
//! Every solution is checked by its residual; an ill-conditioned system is reported, never
//! returned as a result.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, DVector};

/// Scaled pivots below this are zero energy modes (the scaled matrix has a unit diagonal).
pub const ZERO_PIVOT: f64 = 1e-11;

/// Outcome of a linear solve.
#[derive(Debug, Clone)]
pub struct LinearSolution {
    pub x: DVector<f64>,
    /// Relative residual `||S (K x - f)|| / ||S f||` with the Jacobi scaling S.
    pub residual: f64,
    /// Smallest pivot of the scaled Cholesky factorisation (1 for a perfectly decoupled
    /// system, near 0 near a singularity); `None` for LU.
    pub min_pivot: Option<f64>,
    /// Unloaded zero energy modes that were pinned.
    pub free_modes: usize,
    pub method: &'static str,
}

/// Why a linear solve failed.
#[derive(Debug, Clone)]
pub enum LinearError {
    /// Zero energy mode on which the load does work; the free motion in reduced DOFs.
    Mechanism { mode: Option<DVector<f64>> },
    /// Factorisation failed or the residual check failed.
    IllConditioned { residual: f64 },
}

fn scaling(diag: impl Iterator<Item = f64>) -> Vec<f64> {
    diag.map(|d| if d > 0.0 { 1.0 / d.sqrt() } else { 1.0 })
        .collect()
}

/// A symmetric matrix in skyline (profile) storage, the classic storage of structure
/// matrices: column `c` keeps its upper-triangle rows `first[c]..=c` contiguously. A
/// Cholesky factor `A = U^T U` has no entry outside this envelope, so the factorisation works
/// in place of it, with contiguous dot products and without touching the zeros beyond the
/// profile.
#[derive(Debug, Clone)]
pub struct Skyline {
    first: Vec<usize>,
    /// Column `c` is `data[start[c]..start[c + 1]]`, rows `first[c]..=c`.
    start: Vec<usize>,
    data: Vec<f64>,
}

impl Skyline {
    /// A zero matrix with the envelope `first` (`first[c] <= c`: the first row of column `c`
    /// that may be non-zero).
    pub fn zeros(first: Vec<usize>) -> Self {
        let mut start = Vec::with_capacity(first.len() + 1);
        start.push(0);
        for (c, &f) in first.iter().enumerate() {
            debug_assert!(f <= c);
            start.push(start[c] + c + 1 - f);
        }
        let data = vec![0.0; start[first.len()]];
        Skyline { first, start, data }
    }

    pub fn n(&self) -> usize {
        self.first.len()
    }

    /// Rows `first(c)..=c` of column `c`.
    pub fn column_mut(&mut self, c: usize) -> (usize, &mut [f64]) {
        (
            self.first[c],
            &mut self.data[self.start[c]..self.start[c + 1]],
        )
    }

    fn column(&self, c: usize) -> &[f64] {
        &self.data[self.start[c]..self.start[c + 1]]
    }

    pub fn diagonal(&self, c: usize) -> f64 {
        self.data[self.start[c + 1] - 1]
    }

    /// Removes DOF `j`: its row and column become zero.
    pub fn clear(&mut self, j: usize) {
        let (f, col) = self.column_mut(j);
        col.fill(0.0);
        debug_assert!(f <= j);
        for c in j + 1..self.n() {
            if self.first[c] <= j {
                let p = self.start[c] + j - self.first[c];
                self.data[p] = 0.0;
            }
        }
    }

    /// `S A S` for the diagonal scaling `s`.
    fn scaled(&self, s: &[f64]) -> Skyline {
        let mut u = self.clone();
        for c in 0..self.n() {
            let (first, col) = u.column_mut(c);
            let sc = s[c];
            for (v, &sr) in col.iter_mut().zip(&s[first..=c]) {
                *v *= sr * sc;
            }
        }
        u
    }

    /// `A x`.
    fn mul(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.n()];
        for c in 0..self.n() {
            let f = self.first[c];
            let col = self.column(c);
            let (upper, diag) = col.split_at(col.len() - 1);
            let xc = x[c];
            for (yr, &a) in y[f..c].iter_mut().zip(upper) {
                *yr += a * xc;
            }
            y[c] += dot(upper, &x[f..c]) + diag[0] * xc;
        }
        y
    }

    /// The full matrix, column-major.
    fn to_dense(&self) -> Vec<f64> {
        let n = self.n();
        let mut a = vec![0.0; n * n];
        for c in 0..n {
            for (r, &v) in (self.first[c]..=c).zip(self.column(c)) {
                a[c * n + r] = v;
                a[r * n + c] = v;
            }
        }
        a
    }
}

/// `sum a_i b_i` with four partial sums, so that the products pipeline (and vectorise)
/// instead of waiting on one another.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Solve of the symmetric system `a x = f` (skyline storage) with the Jacobi scaling. DOFs
/// without any stiffness (a zero row and column) need not be removed first: the
/// factorisation pins them as free modes when the load does not act on them, and the
/// residual check sees it when it does.
pub fn solve_skyline(
    a: &Skyline,
    f: &[f64],
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let n = a.n();
    if n == 0 {
        return Ok(no_dof());
    }
    let s = scaling((0..n).map(|c| a.diagonal(c)));
    let fs: Vec<f64> = f.iter().zip(&s).map(|(fi, si)| fi * si).collect();
    // Zero pivots are pinned without looking at their modes first: a load that works on one
    // cannot be balanced, which the residual check below sees; only then are the modes
    // computed, to name the mechanism.
    let mut u = a.scaled(&s);
    let cholesky = skyline_cholesky(&mut u, &fs, false)?;
    let (mut y, min_pivot, free_modes, method) = match &cholesky {
        Some((pinned, min_pivot)) => {
            let mut y = fs.clone();
            forward(&u, pinned, &mut y);
            backward(&u, pinned, &mut y, n);
            let free = pinned.iter().filter(|&&p| p).count();
            let method = if free == 0 {
                "dense cholesky"
            } else {
                "dense semidefinite cholesky"
            };
            (y, Some(*min_pivot), free, method)
        }
        // Indefinite: LU of the full scaled matrix.
        None => lu(&a.scaled(&s).to_dense(), &fs, n)?,
    };
    // Relative residual ||S (K x - f)|| / ||S f|| of x = S y, with rs = S (f - K x).
    let residual_of = |y: &[f64]| {
        let x: Vec<f64> = y.iter().zip(&s).map(|(yi, si)| yi * si).collect();
        let mut rs = a.mul(&x);
        for ((ri, fi), si) in rs.iter_mut().zip(f).zip(&s) {
            *ri = (fi - *ri) * si;
        }
        let residual = norm(&rs) / norm(&fs).max(f64::MIN_POSITIVE);
        (residual, rs)
    };
    let (mut residual, mut rs) = residual_of(&y);
    // A stiff element among soft ones (a gripper at 1e10 N/m) leaves the factorisation's
    // rounding in the residual: up to two steps of iterative refinement with the same factor
    // remove it. A pose that is ill-conditioned in fact keeps its residual and is reported.
    if let Some((pinned, _)) = &cholesky {
        for _ in 0..2 {
            if residual <= residual_tol || !residual.is_finite() {
                break;
            }
            forward(&u, pinned, &mut rs);
            backward(&u, pinned, &mut rs, n);
            let refined: Vec<f64> = y.iter().zip(&rs).map(|(a, b)| a + b).collect();
            let (r2, rs2) = residual_of(&refined);
            if r2.is_nan() || r2 >= residual {
                break;
            }
            (y, residual, rs) = (refined, r2, rs2);
        }
    }
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    if unacceptable(residual, residual_tol, &x) {
        if free_modes > 0 {
            // Was it a loaded free motion? Factorise again, now checking each mode.
            let mut u = a.scaled(&s);
            if let Err(e) = skyline_cholesky(&mut u, &fs, true) {
                return Err(match e {
                    LinearError::Mechanism { mode: Some(v) } => LinearError::Mechanism {
                        mode: Some(DVector::from_fn(n, |i, _| v[i] * s[i])),
                    },
                    other => other,
                });
            }
        }
        return Err(LinearError::IllConditioned { residual });
    }
    Ok(LinearSolution {
        x,
        residual,
        min_pivot,
        free_modes,
        method,
    })
}

fn no_dof() -> LinearSolution {
    // Nothing left to solve (every DOF was free and unloaded, and pinned).
    LinearSolution {
        x: DVector::zeros(0),
        residual: 0.0,
        min_pivot: None,
        free_modes: 0,
        method: "none (no stiff DOF)",
    }
}

/// Whether a solution fails its check: a residual above the tolerance (or NaN), or a
/// displacement that is not finite.
fn unacceptable(residual: f64, residual_tol: f64, x: &DVector<f64>) -> bool {
    residual.is_nan() || residual > residual_tol || x.iter().any(|v| !v.is_finite())
}

/// Euclidean norm, scaled by the largest entry so that loads of 1e200 do not overflow.
fn norm(v: &[f64]) -> f64 {
    let amax = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if amax == 0.0 || !amax.is_finite() {
        return amax;
    }
    amax * v
        .iter()
        .map(|x| (x / amax) * (x / amax))
        .sum::<f64>()
        .sqrt()
}

/// Dense LU solve of the general (non-symmetric) system `k[idx, idx] x = f` with the Jacobi
/// scaling: `k` is column-major with leading dimension `ld`, `idx` (length n) picks and
/// orders its rows and columns, so a caller passes a compaction without copying the matrix
/// first. `f` and the solution are in the order of `idx`.
pub fn solve_dense_indexed(
    k: &[f64],
    ld: usize,
    idx: &[usize],
    f: &[f64],
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let n = idx.len();
    if n == 0 {
        return Ok(no_dof());
    }
    let s = scaling(idx.iter().map(|&i| k[i * ld + i]));
    // The scaled matrix ks[p, q] = s_p k[idx_p, idx_q] s_q (column-major).
    let mut ks = vec![0.0; n * n];
    for ((out, &j), &sq) in ks.chunks_exact_mut(n).zip(idx).zip(&s) {
        let col = &k[j * ld..(j + 1) * ld];
        for ((o, &i), &sp) in out.iter_mut().zip(idx).zip(&s) {
            *o = col[i] * sp * sq;
        }
    }
    let fs: Vec<f64> = f.iter().zip(&s).map(|(fi, si)| fi * si).collect();
    let (y, min_pivot, free_modes, method) = lu(&ks, &fs, n)?;
    // Relative residual ||Ks y - fs|| / ||fs||.
    let mut r: Vec<f64> = fs.iter().map(|v| -v).collect();
    for (col, &yj) in ks.chunks_exact(n).zip(&y) {
        for (ri, &kij) in r.iter_mut().zip(col) {
            *ri += kij * yj;
        }
    }
    let residual = norm(&r) / norm(&fs).max(f64::MIN_POSITIVE);
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    if unacceptable(residual, residual_tol, &x) {
        return Err(LinearError::IllConditioned { residual });
    }
    Ok(LinearSolution {
        x,
        residual,
        min_pivot,
        free_modes,
        method,
    })
}

type Lu = (Vec<f64>, Option<f64>, usize, &'static str);

fn lu(ks: &[f64], fs: &[f64], n: usize) -> Result<Lu, LinearError> {
    // nalgebra's LU "succeeds" on singular matrices; the residual check catches those.
    let m = DMatrix::from_column_slice(n, n, ks);
    let y = m
        .lu()
        .solve(&DVector::from_column_slice(fs))
        .ok_or(LinearError::Mechanism { mode: None })?;
    Ok((y.as_slice().to_vec(), None, 0, "dense lu"))
}

/// Cholesky `A = U^T U` in place of a positive semidefinite scaled matrix in skyline
/// storage, column by column (for column c: `u_rc = (a_rc - sum_k u_kr u_kc) / u_rr` for the
/// rows r of its profile, then `u_cc = sqrt(a_cc - sum_k u_kc^2)`). A (nearly) zero pivot is
/// a zero energy mode: its DOF is pinned (held at zero, its entries in later columns zero)
/// when the load does no work on it (`check_modes`; otherwise pinned unchecked, for the
/// residual to judge), or reported as a mechanism with its free motion. `None` when the
/// matrix is indefinite (then LU is used). Returns the pinned DOFs and the smallest pivot.
fn skyline_cholesky(
    u: &mut Skyline,
    f: &[f64],
    check_modes: bool,
) -> Result<Option<(Vec<bool>, f64)>, LinearError> {
    let n = u.n();
    let mut pinned = vec![false; n];
    // 1 / u_rr: a multiplication is shorter than a division on the chain of dependent
    // entries of a column.
    let mut inverse = vec![0.0; n];
    let mut min_pivot = f64::INFINITY;
    let fnorm = norm(f).max(f64::MIN_POSITIVE);
    for c in 0..n {
        let fc = u.first[c];
        // Columns r < c are final; split them off from column c.
        let (done, rest) = u.data.split_at_mut(u.start[c]);
        let col_c = &mut rest[..c + 1 - fc];
        for r in fc..c {
            if pinned[r] {
                col_c[r - fc] = 0.0;
                continue;
            }
            let fr = u.first[r];
            let col_r = &done[u.start[r]..u.start[r + 1]];
            let k0 = fc.max(fr);
            // The last term apart: it needs the entry just computed, the dot product over the
            // others does not, so the two overlap.
            let (s, last) = if r > k0 {
                (
                    dot(&col_r[k0 - fr..r - 1 - fr], &col_c[k0 - fc..r - 1 - fc]),
                    col_r[r - 1 - fr] * col_c[r - 1 - fc],
                )
            } else {
                (0.0, 0.0)
            };
            col_c[r - fc] = ((col_c[r - fc] - s) - last) * inverse[r];
        }
        let (upper, diag) = col_c.split_at_mut(c - fc);
        let d = diag[0] - dot(upper, upper);
        if d <= ZERO_PIVOT {
            if d < -1e-6 {
                return Ok(None);
            }
            if check_modes {
                // Zero energy mode: v_c = 1, v_i = 0 for i > c, and the leading block
                // solves A11 v1 = -a1c, i.e. U11 v1 = -z with U11^T z = a1c, which is the
                // column just computed.
                let mut v = vec![0.0; n];
                for (vr, &z) in v[fc..c].iter_mut().zip(upper.iter()) {
                    *vr = -z;
                }
                backward(u, &pinned, &mut v, c);
                v[c] = 1.0;
                let work =
                    v.iter().zip(f).map(|(a, b)| a * b).sum::<f64>().abs() / (norm(&v) * fnorm);
                if work > 1e-9 {
                    return Err(LinearError::Mechanism {
                        mode: Some(DVector::from_vec(v)),
                    });
                }
            }
            pinned[c] = true;
            continue;
        }
        min_pivot = min_pivot.min(d);
        diag[0] = d.sqrt();
        inverse[c] = 1.0 / diag[0];
    }
    Ok(Some((pinned, min_pivot.min(1.0))))
}

/// Forward substitution `U^T z = b` in place; pinned DOFs are zero.
fn forward(u: &Skyline, pinned: &[bool], y: &mut [f64]) {
    for c in 0..u.n() {
        if pinned[c] {
            y[c] = 0.0;
            continue;
        }
        let fc = u.first[c];
        let col = u.column(c);
        let (upper, diag) = col.split_at(col.len() - 1);
        y[c] = (y[c] - dot(upper, &y[fc..c])) / diag[0];
    }
}

/// Backward substitution `U x = z` in place over the leading `m` DOFs; pinned DOFs are zero.
fn backward(u: &Skyline, pinned: &[bool], y: &mut [f64], m: usize) {
    for c in (0..m).rev() {
        if pinned[c] {
            y[c] = 0.0;
            continue;
        }
        let fc = u.first[c];
        let col = u.column(c);
        let (upper, diag) = col.split_at(col.len() - 1);
        let xc = y[c] / diag[0];
        y[c] = xc;
        if xc != 0.0 {
            for (yk, &a) in y[fc..c].iter_mut().zip(upper) {
                *yk -= a * xc;
            }
        }
    }
}

/// Sparse solve from triplets (duplicates are summed).
pub fn solve_sparse(
    n: usize,
    triplets: &[(usize, usize, f64)],
    f: &DVector<f64>,
    symmetric: bool,
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let mut diag = vec![0.0; n];
    for &(r, c, v) in triplets {
        if r == c {
            diag[r] += v;
        }
    }
    let s = scaling(diag.into_iter());
    let scaled: Vec<Triplet<usize, usize, f64>> = triplets
        .iter()
        .map(|&(r, c, v)| Triplet::new(r, c, v * s[r] * s[c]))
        .collect();
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &scaled)
        .map_err(|_| LinearError::IllConditioned { residual: f64::NAN })?;
    let fs = DVector::from_fn(n, |i, _| f[i] * s[i]);
    let mut rhs = faer::Mat::<f64>::from_fn(n, 1, |i, _| fs[i]);
    let method = if symmetric {
        match a.sp_cholesky(faer::Side::Lower) {
            Ok(llt) => {
                llt.solve_in_place(rhs.as_mut());
                "sparse cholesky (faer, amd ordering)"
            }
            // A positive semidefinite stiffness matrix without a positive pivot is singular.
            Err(_) => return Err(LinearError::Mechanism { mode: None }),
        }
    } else {
        let lu = a
            .sp_lu()
            .map_err(|_| LinearError::Mechanism { mode: None })?;
        lu.solve_in_place(rhs.as_mut());
        "sparse lu (faer)"
    };
    let y = DVector::from_fn(n, |i, _| rhs[(i, 0)]);
    // residual with the scaled triplets
    let mut r = -fs.clone();
    for t in &scaled {
        r[t.row] += t.val * y[t.col];
    }
    let residual = r.norm() / fs.norm().max(f64::MIN_POSITIVE);
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    if unacceptable(residual, residual_tol, &x) {
        return Err(LinearError::IllConditioned { residual });
    }
    Ok(LinearSolution {
        x,
        residual,
        min_pivot: None,
        free_modes: 0,
        method,
    })
}
