//! Linear solvers for the structure equation `K dx = f` (eq. 5.2).
//!
//! - Dense (below [`super::SolveOptions::sparse_from`] DOF): nalgebra's Cholesky of the Jacobi
//!   scaled matrix. When a pivot is (nearly) zero, a semidefinite Cholesky finds each zero
//!   energy mode, checks that the load does no work on it (then the mode is an unloaded free
//!   motion, e.g. a two-force link spinning about its own axis, and it is pinned) or reports the
//!   mechanism with its free motion. A non-symmetric matrix (a user element) goes to LU.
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

/// What a dense matrix buffer holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// A general (non-symmetric) matrix, solved by LU.
    Full,
    /// A symmetric matrix, both triangles filled.
    Symmetric,
    /// A symmetric matrix of which only the lower triangle (row >= column) is filled.
    Lower,
}

/// Dense solve of the system `k[idx, idx] x = f` with the Jacobi scaling: `k` is column-major
/// with leading dimension `ld`, `idx` (length n) picks and orders its rows and columns, so a
/// caller passes a compaction without copying the matrix first. `f` and the solution are in
/// the order of `idx`.
pub fn solve_dense_indexed(
    k: &[f64],
    ld: usize,
    idx: &[usize],
    f: &[f64],
    storage: Storage,
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let symmetric = storage != Storage::Full;
    let n = idx.len();
    if n == 0 {
        // Nothing left to solve (every DOF was free and unloaded, and pinned).
        return Ok(LinearSolution {
            x: DVector::zeros(0),
            residual: 0.0,
            min_pivot: None,
            free_modes: 0,
            method: "none (no stiff DOF)",
        });
    }
    let s = scaling(idx.iter().map(|&i| k[i * ld + i]));
    // The scaled matrix ks[p, q] = s_p k[idx_p, idx_q] s_q (column-major).
    let mut ks = vec![0.0; n * n];
    // A contiguous `idx` (no DOF removed, natural order) is a plain strided copy.
    let contiguous = idx.iter().enumerate().all(|(p, &i)| i == idx[0] + p);
    for ((out, &j), &sq) in ks.chunks_exact_mut(n).zip(idx).zip(&s) {
        let col = &k[j * ld..(j + 1) * ld];
        if storage == Storage::Lower {
            // Entry (i, j) of the upper triangle is stored at (j, i).
            for ((o, &i), &sp) in out.iter_mut().zip(idx).zip(&s) {
                let kij = if i >= j { col[i] } else { k[i * ld + j] };
                *o = kij * sp * sq;
            }
        } else if contiguous {
            let col = &col[idx[0]..idx[0] + n];
            for ((o, &kij), &sp) in out.iter_mut().zip(col).zip(&s) {
                *o = kij * sp * sq;
            }
        } else {
            for ((o, &i), &sp) in out.iter_mut().zip(idx).zip(&s) {
                *o = col[i] * sp * sq;
            }
        }
    }
    solve_scaled(ks, n, &s, f, symmetric, residual_tol)
}

/// Dense solve of `a x = f` for an `n x n` column-major matrix the caller gives away: it is
/// scaled and factorised in place, without a copy. DOFs without any stiffness (a zero row and
/// column) need not be removed first: the factorisation pins them as free modes when the load
/// does not act on them, and reports a mechanism when it does.
pub fn solve_dense_owned(
    mut a: Vec<f64>,
    n: usize,
    f: &[f64],
    storage: Storage,
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    if n == 0 {
        return solve_dense_indexed(&a, 0, &[], f, storage, residual_tol);
    }
    let s = scaling((0..n).map(|i| a[i * n + i]));
    if storage == Storage::Full {
        for (col, &sq) in a.chunks_exact_mut(n).zip(&s) {
            for (v, &sp) in col.iter_mut().zip(&s) {
                *v *= sp * sq;
            }
        }
    } else {
        // Scale the lower triangle and copy it to the upper one (the residual reads that).
        for j in 0..n {
            let sj = s[j];
            for i in j..n {
                let v = a[j * n + i] * s[i] * sj;
                a[j * n + i] = v;
                a[i * n + j] = v;
            }
        }
    }
    solve_scaled(a, n, &s, f, storage != Storage::Full, residual_tol)
}

/// Factorises and solves the Jacobi scaled matrix `ks` (`s` the scaling, `f` unscaled), then
/// checks the residual.
fn solve_scaled(
    ks: Vec<f64>,
    n: usize,
    s: &[f64],
    f: &[f64],
    symmetric: bool,
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let fs: Vec<f64> = f.iter().zip(s).map(|(fi, si)| fi * si).collect();
    let (y, min_pivot, free_modes, method, ks) = if symmetric {
        // The factorisation overwrites the lower triangle and keeps the upper one; the residual
        // reads the upper triangle and this diagonal.
        let diag: Vec<f64> = (0..n).map(|i| ks[i * n + i]).collect();
        // Zero pivots are pinned without looking at their modes first: a load that works on
        // one cannot be balanced, which the residual check below sees; only then are the
        // modes computed, to name the mechanism.
        match semidefinite_cholesky(ks, &fs, n, false)? {
            Ok((y, mp, free, upper)) => {
                let method = if free == 0 {
                    "dense cholesky"
                } else {
                    "dense semidefinite cholesky"
                };
                (y, Some(mp), free, method, Scaled::Upper(upper, diag))
            }
            Err(ks) => {
                // Indefinite: LU of the matrix rebuilt from the upper triangle it kept.
                let ks = restore_from_upper(ks, &diag, n);
                let (y, mp, free, method) = lu(&ks, &fs, n)?;
                (y, mp, free, method, Scaled::Full(ks))
            }
        }
    } else {
        let (y, mp, free, method) = lu(&ks, &fs, n)?;
        (y, mp, free, method, Scaled::Full(ks))
    };
    // Relative residual ||Ks y - fs|| / ||fs||.
    let mut r = fs.iter().map(|v| -v).collect::<Vec<f64>>();
    match &ks {
        Scaled::Full(ks) => {
            for (col, &yj) in ks.chunks_exact(n).zip(&y) {
                if yj != 0.0 {
                    for (ri, &kij) in r.iter_mut().zip(col) {
                        *ri += kij * yj;
                    }
                }
            }
        }
        Scaled::Upper(u, diag) => {
            for q in 0..n {
                r[q] += diag[q] * y[q];
                let col = &u[q * n..q * n + q];
                let yq = y[q];
                let mut acc = 0.0;
                for ((rp, &a), &yp) in r[..q].iter_mut().zip(col).zip(&y[..q]) {
                    *rp += a * yq;
                    acc += a * yp;
                }
                r[q] += acc;
            }
        }
    }
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let residual = norm(&r) / norm(&fs).max(f64::MIN_POSITIVE);
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    if residual.is_nan() || residual > residual_tol || x.iter().any(|v| !v.is_finite()) {
        if let Scaled::Upper(u, diag) = ks {
            if free_modes > 0 {
                // Was it a loaded free motion? Factorise again, now checking each mode.
                let a = restore_from_upper(u, &diag, n);
                if let Err(e) = semidefinite_cholesky(a, &fs, n, true) {
                    return Err(match e {
                        LinearError::Mechanism { mode: Some(v) } => LinearError::Mechanism {
                            mode: Some(DVector::from_fn(n, |i, _| v[i] * s[i])),
                        },
                        other => other,
                    });
                }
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

/// The symmetric matrix again from a factorised buffer: its strict upper triangle (which the
/// factorisation keeps) mirrored into the lower one, and the saved diagonal.
fn restore_from_upper(mut a: Vec<f64>, diag: &[f64], n: usize) -> Vec<f64> {
    for j in 0..n {
        a[j * n + j] = diag[j];
        for i in j + 1..n {
            a[j * n + i] = a[i * n + j];
        }
    }
    a
}

/// The scaled matrix kept for the residual.
enum Scaled {
    Full(Vec<f64>),
    /// The upper triangle (column-major n x n buffer) and the diagonal.
    Upper(Vec<f64>, Vec<f64>),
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

/// Cholesky `A = L L^T` of a positive semidefinite scaled matrix (n x n, column-major) that
/// pins zero pivots whose mode the load does not excite. `Ok(Err(matrix))` when the matrix is
/// indefinite (then LU is used; the strict upper triangle is intact). The factor is computed in place of the lower triangle; the
/// strict upper triangle is left as it was and returned with the solution.
///
/// Right-looking: after column j of L is known, it updates the trailing columns, skipping the
/// zero entries of L. Every entry receives the same subtractions in the same order as the
/// textbook left-looking form (`a_ij - sum_k l_ik l_jk`, k ascending), so the result is the
/// same to the bit, but the inner loops run over contiguous memory without a dependency
/// chain, and the sparsity of a structure matrix (a node couples to few others) is used.
#[allow(clippy::type_complexity)]
fn semidefinite_cholesky(
    a: Vec<f64>,
    f: &[f64],
    n: usize,
    check_modes: bool,
) -> Result<Result<(Vec<f64>, f64, usize, Vec<f64>), Vec<f64>>, LinearError> {
    // Lower triangle of L, column-major: column j is l[j * n + j..(j + 1) * n]; `rows`
    // lists the rows i > j where column j is non-zero. The strict upper triangle keeps A.
    let mut l = a;
    let mut rows = Rows {
        start: vec![0; n + 1],
        // Room for a full lower triangle: growing this buffer on the way costs more than it.
        index: Vec::with_capacity(n * (n + 1) / 2),
    };
    let mut pinned = vec![false; n];
    let mut min_pivot = f64::INFINITY;
    let fnorm = f
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt()
        .max(f64::MIN_POSITIVE);
    for j in 0..n {
        let d = l[j * n + j];
        if d <= ZERO_PIVOT {
            if d < -1e-6 {
                return Ok(Err(l));
            }
            if !check_modes {
                pinned[j] = true;
                rows.start[j + 1] = rows.index.len();
                continue;
            }
            // Zero energy mode: v_j = 1, v_i = 0 for i > j, and the leading block solves
            // A11 v1 = -a1j over the DOFs that are not pinned.
            let mut v: Vec<f64> = (0..n)
                .map(|i| {
                    if i < j && !pinned[i] {
                        -l[j * n + i]
                    } else {
                        0.0
                    }
                })
                .collect();
            // A DOF without any coupling (no element acts on it) is its own mode.
            if v.iter().any(|&x| x != 0.0) {
                forward(&l, &rows, &pinned, n, &mut v, j);
                backward(&l, &rows, &pinned, n, &mut v, j);
            }
            v[j] = 1.0;
            let vnorm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let work = v.iter().zip(f).map(|(a, b)| a * b).sum::<f64>().abs() / (vnorm * fnorm);
            if work > 1e-9 {
                return Err(LinearError::Mechanism {
                    mode: Some(DVector::from_vec(v)),
                });
            }
            pinned[j] = true;
            rows.start[j + 1] = rows.index.len();
            continue;
        }
        min_pivot = min_pivot.min(d);
        let ljj = d.sqrt();
        l[j * n + j] = ljj;
        let first = rows.index.len();
        rows.index
            .extend((j + 1..n).filter(|&i| l[j * n + i] != 0.0));
        rows.start[j + 1] = rows.index.len();
        let nz = &rows.index[first..];
        for &i in nz {
            l[j * n + i] /= ljj;
        }
        // Trailing update: column m (> j) loses l_ij l_mj for i >= m, over the non-zero
        // entries of column j only (skipping a zero product leaves an entry unchanged).
        let (head, tail) = l.split_at_mut((j + 1) * n);
        let col_j = &head[j * n..];
        for (p, &m) in nz.iter().enumerate() {
            let lmj = col_j[m];
            let col_m = &mut tail[(m - j - 1) * n..(m - j) * n];
            for &i in &nz[p..] {
                col_m[i] -= col_j[i] * lmj;
            }
        }
    }
    // Solve with pinned DOFs at zero.
    let mut y = f.to_vec();
    forward(&l, &rows, &pinned, n, &mut y, n);
    backward(&l, &rows, &pinned, n, &mut y, n);
    let free = pinned.iter().filter(|&&p| p).count();
    Ok(Ok((y, min_pivot.min(1.0), free, l)))
}

/// The rows of the non-zero entries below the diagonal of each column of L.
struct Rows {
    start: Vec<usize>,
    index: Vec<usize>,
}

impl Rows {
    fn of(&self, j: usize) -> &[usize] {
        // Columns not factored yet (a zero-energy mode's partial solve) have no entries.
        let end = self.start[j + 1].max(self.start[j]);
        &self.index[self.start[j]..end]
    }
}

/// Forward substitution `L y = b` over the leading `m` DOFs, by columns (each entry receives
/// its subtractions in ascending column order); pinned DOFs are zero.
fn forward(l: &[f64], rows: &Rows, pinned: &[bool], n: usize, y: &mut [f64], m: usize) {
    for i in 0..m {
        if pinned[i] {
            y[i] = 0.0;
            continue;
        }
        y[i] /= l[i * n + i];
        let yi = y[i];
        if yi != 0.0 {
            let col = &l[i * n..(i + 1) * n];
            let below = rows.of(i);
            let below = &below[..below.partition_point(|&k| k < m)];
            for &k in below {
                y[k] -= col[k] * yi;
            }
        }
    }
}

/// Backward substitution `L^T x = y` over the leading `m` DOFs; pinned DOFs are zero.
fn backward(l: &[f64], rows: &Rows, pinned: &[bool], n: usize, y: &mut [f64], m: usize) {
    for i in (0..m).rev() {
        if pinned[i] {
            y[i] = 0.0;
            continue;
        }
        let mut s = y[i];
        let col = &l[i * n..(i + 1) * n];
        let below = rows.of(i);
        for &k in &below[..below.partition_point(|&k| k < m)] {
            s -= col[k] * y[k];
        }
        y[i] = s / l[i * n + i];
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
    if residual.is_nan() || residual > residual_tol || x.iter().any(|v| !v.is_finite()) {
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
