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

/// Dense solve of a (symmetric or not) stiffness matrix.
pub fn solve_dense(
    k: &DMatrix<f64>,
    f: &DVector<f64>,
    symmetric: bool,
    residual_tol: f64,
) -> Result<LinearSolution, LinearError> {
    let n = k.nrows();
    let s = scaling(k.diagonal().iter().copied());
    let ks = DMatrix::from_fn(n, n, |i, j| k[(i, j)] * s[i] * s[j]);
    let fs = DVector::from_fn(n, |i, _| f[i] * s[i]);
    let (y, min_pivot, free_modes, method) = if symmetric {
        match ks.clone().cholesky() {
            Some(ch) if ch.l_dirty().diagonal().min().powi(2) > 1e3 * ZERO_PIVOT => {
                let mp = ch.l_dirty().diagonal().min().powi(2);
                (ch.solve(&fs), Some(mp), 0, "dense cholesky")
            }
            _ => match semidefinite_cholesky(&ks, &fs).map_err(|e| match e {
                LinearError::Mechanism { mode: Some(v) } => LinearError::Mechanism {
                    mode: Some(DVector::from_fn(n, |i, _| v[i] * s[i])),
                },
                other => other,
            })? {
                Some((y, mp, free)) => (y, Some(mp), free, "dense semidefinite cholesky"),
                None => lu(&ks, &fs)?,
            },
        }
    } else {
        lu(&ks, &fs)?
    };
    let residual = (&ks * &y - &fs).norm() / fs.norm().max(f64::MIN_POSITIVE);
    let x = DVector::from_fn(n, |i, _| y[i] * s[i]);
    if residual.is_nan() || residual > residual_tol || x.iter().any(|v| !v.is_finite()) {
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

type Lu = (DVector<f64>, Option<f64>, usize, &'static str);

fn lu(ks: &DMatrix<f64>, fs: &DVector<f64>) -> Result<Lu, LinearError> {
    // nalgebra's LU "succeeds" on singular matrices; the residual check catches those.
    let y = ks
        .clone()
        .lu()
        .solve(fs)
        .ok_or(LinearError::Mechanism { mode: None })?;
    Ok((y, None, 0, "dense lu"))
}

/// Cholesky of a positive semidefinite scaled matrix that pins zero pivots whose mode the load
/// does not excite. `Ok(None)` when the matrix is indefinite (then LU is used).
#[allow(clippy::type_complexity)]
fn semidefinite_cholesky(
    a: &DMatrix<f64>,
    f: &DVector<f64>,
) -> Result<Option<(DVector<f64>, f64, usize)>, LinearError> {
    let n = a.nrows();
    let mut l = DMatrix::<f64>::zeros(n, n);
    let mut pinned = vec![false; n];
    let mut min_pivot = f64::INFINITY;
    let fnorm = f.norm().max(f64::MIN_POSITIVE);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d <= ZERO_PIVOT {
            if d < -1e-6 {
                return Ok(None);
            }
            // Zero energy mode: v_j = 1, v_i = 0 for i > j, and the leading block solves
            // A11 v1 = -a1j over the DOFs that are not pinned.
            let mut rhs = DVector::from_fn(j, |i, _| if pinned[i] { 0.0 } else { -a[(i, j)] });
            // forward: L y = rhs
            for i in 0..j {
                if pinned[i] {
                    rhs[i] = 0.0;
                    continue;
                }
                let mut s = rhs[i];
                for k in 0..i {
                    s -= l[(i, k)] * rhs[k];
                }
                rhs[i] = s / l[(i, i)];
            }
            // backward: L^T v = y
            for i in (0..j).rev() {
                if pinned[i] {
                    rhs[i] = 0.0;
                    continue;
                }
                let mut s = rhs[i];
                for k in i + 1..j {
                    s -= l[(k, i)] * rhs[k];
                }
                rhs[i] = s / l[(i, i)];
            }
            let mut v = DVector::zeros(n);
            v.rows_mut(0, j).copy_from(&rhs);
            v[j] = 1.0;
            let work = v.dot(f).abs() / (v.norm() * fnorm);
            if work > 1e-9 {
                return Err(LinearError::Mechanism { mode: Some(v) });
            }
            pinned[j] = true;
            continue;
        }
        min_pivot = min_pivot.min(d);
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    // Solve with pinned DOFs at zero.
    let mut y = f.clone();
    for i in 0..n {
        if pinned[i] {
            y[i] = 0.0;
            continue;
        }
        let mut s = y[i];
        for k in 0..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        if pinned[i] {
            y[i] = 0.0;
            continue;
        }
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[(k, i)] * y[k];
        }
        y[i] = s / l[(i, i)];
    }
    let free = pinned.iter().filter(|&&p| p).count();
    Ok(Some((y, min_pivot.min(1.0), free)))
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
