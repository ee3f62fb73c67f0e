//! End-to-end: Clarabel SDPs solved through the crate's pure-Rust
//! BLAS/LAPACK (no system library is linked), checked against optima known
//! in closed form.  Building this file at all proves the test-harness link;
//! `ensure_linked()` is what puts the provider crate on that link line,
//! since nothing else here refers to it.
//!
//! Clarabel's `PSDTriangleConeT(n)` takes the upper triangle column by
//! column, off-diagonal entries scaled by sqrt(2), so that
//! `svec(X)·svec(Y) = <X, Y>` (Frobenius).  Cones of order >= 4 are used
//! where the point is to reach the LAPACK paths: for n <= 3 Clarabel uses
//! closed-form Cholesky/eigen/SVD and only calls the BLAS routines.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{PSDTriangleConeT, ZeroConeT},
};
use gridpoll::relax::lapack::ensure_linked;
use nalgebra::DMatrix;

fn svec(x: &DMatrix<f64>) -> Vec<f64> {
    let n = x.nrows();
    let mut v = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            v.push(if i == j {
                x[(i, j)]
            } else {
                x[(i, j)] * std::f64::consts::SQRT_2
            });
        }
    }
    v
}

fn smat(v: &[f64], n: usize) -> DMatrix<f64> {
    let mut x = DMatrix::zeros(n, n);
    let mut k = 0;
    for j in 0..n {
        for i in 0..=j {
            let val = if i == j {
                v[k]
            } else {
                v[k] / std::f64::consts::SQRT_2
            };
            x[(i, j)] = val;
            x[(j, i)] = val;
            k += 1;
        }
    }
    x
}

/// The `n × n` second-difference matrix tridiag(-1, 2, -1), whose
/// eigenvalues are `2 - 2 cos(k pi / (n + 1))`, `k = 1..n`.
fn second_difference(n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| match i.abs_diff(j) {
        0 => 2.0,
        1 => -1.0,
        _ => 0.0,
    })
}

/// Dense matrix as a CSC matrix (explicit zeros dropped).
fn csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..cols {
        for i in 0..rows {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

struct Solved {
    x: Vec<f64>,
    cost: f64,
}

fn solve(
    p: &DMatrix<f64>,
    q: &[f64],
    a: &DMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Solved {
    ensure_linked();
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&csc(p), q, &csc(a), b, cones, settings)
        .expect("well-formed problem data");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    Solved {
        x: solver.solution.x.clone(),
        cost: solver.info.cost_primal,
    }
}

/// min t  s.t.  t I - C ⪰ 0   has optimum  t = lambda_max(C).
#[test]
fn max_eigenvalue_of_second_difference_matrix() {
    let n = 6;
    let c = second_difference(n);
    let want = 2.0 + 2.0 * (std::f64::consts::PI / (n as f64 + 1.0)).cos();
    // s = b - A t = svec(t I - C): A's one column is -svec(I), b = -svec(C).
    let nv = n * (n + 1) / 2;
    let a = DMatrix::from_iterator(
        nv,
        1,
        svec(&DMatrix::identity(n, n)).into_iter().map(|v| -v),
    );
    let b: Vec<f64> = svec(&c).into_iter().map(|v| -v).collect();
    let r = solve(
        &DMatrix::zeros(1, 1),
        &[1.0],
        &a,
        &b,
        &[PSDTriangleConeT(n)],
    );
    assert!(
        (r.x[0] - want).abs() < 1e-7 * want,
        "t = {}, want {want}",
        r.x[0]
    );
    assert!((r.cost - want).abs() < 1e-7 * want);
}

/// min tr X  s.t.  <A, X> = 1, X ⪰ 0  has optimum 1 / lambda_max(A), attained
/// at X = v v^T / lambda_max.  With A the 5x5 second difference,
/// lambda_max = 2 + 2 cos(pi/6) = 2 + sqrt 3, so the optimum is 2 - sqrt 3.
#[test]
fn min_trace_with_one_linear_constraint() {
    let n = 5;
    let nv = n * (n + 1) / 2;
    let amat = second_difference(n);
    let want = 2.0 - 3f64.sqrt();
    // Rows: -x ∈ ... gives s = x ∈ PSD; then <A, X> = svec(A)·x = 1.
    let mut a = DMatrix::zeros(nv + 1, nv);
    for i in 0..nv {
        a[(i, i)] = -1.0;
    }
    for (j, v) in svec(&amat).into_iter().enumerate() {
        a[(nv, j)] = v;
    }
    let mut b = vec![0.0; nv];
    b.push(1.0);
    let q = svec(&DMatrix::identity(n, n));
    let r = solve(
        &DMatrix::zeros(nv, nv),
        &q,
        &a,
        &b,
        &[PSDTriangleConeT(n), ZeroConeT(1)],
    );
    assert!((r.cost - want).abs() < 1e-7, "cost {}, want {want}", r.cost);
    // The optimiser is rank one: X = v v^T / lambda_max, trace = 1/lambda_max.
    let x = smat(&r.x, n);
    let tr: f64 = x.diagonal().iter().sum();
    assert!((tr - want).abs() < 1e-7);
    let eig = x.symmetric_eigenvalues();
    let top = eig.iter().copied().fold(f64::MIN, f64::max);
    assert!((top - want).abs() < 1e-6 && eig.iter().all(|&l| l > -1e-7));
}

/// Clarabel's own SDP example (a 3x3 cone, so only the BLAS side is used):
/// min tr X  s.t.  <A, X> = 1, X ⪰ 0 with A = [[1, 2, 4], [2, 3, 5], [4, 5, 6]].
/// The optimum is again 1 / lambda_max(A).
#[test]
fn clarabel_example_sdp() {
    let amat = DMatrix::from_row_slice(3, 3, &[1., 2., 4., 2., 3., 5., 4., 5., 6.]);
    let lambda_max = amat
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::MIN, f64::max);
    let mut a = DMatrix::zeros(7, 6);
    for i in 0..6 {
        a[(i, i)] = -1.0;
    }
    for (j, v) in svec(&amat).into_iter().enumerate() {
        a[(6, j)] = v;
    }
    let mut b = vec![0.0; 6];
    b.push(1.0);
    let q = svec(&DMatrix::identity(3, 3));
    let r = solve(
        &DMatrix::zeros(6, 6),
        &q,
        &a,
        &b,
        &[PSDTriangleConeT(3), ZeroConeT(1)],
    );
    assert!((r.cost - 1.0 / lambda_max).abs() < 1e-7, "cost {}", r.cost);
}

/// min 1/2 ||X - B||_F^2  s.t.  X ⪰ 0  is the projection of B onto the PSD
/// cone: with B = H diag(d) H for the Householder reflector H = I - 2 e e^T / n
/// (e = ones), the answer is H diag(max(d, 0)) H.
fn projection_case(n: usize, tol: f64) {
    let nv = n * (n + 1) / 2;
    let h = DMatrix::identity(n, n) - DMatrix::from_element(n, n, 2.0 / n as f64);
    let d: Vec<f64> = (0..n)
        .map(|i| {
            if i % 3 == 2 {
                -(i as f64) - 1.0
            } else {
                i as f64 + 0.5
            }
        })
        .collect();
    let bmat = &h * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d.clone())) * &h;
    let want =
        &h * DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            n,
            d.iter().map(|&x| x.max(0.0)),
        )) * &h;
    let q: Vec<f64> = svec(&bmat).into_iter().map(|v| -v).collect();
    let a = -DMatrix::<f64>::identity(nv, nv);
    let r = solve(
        &DMatrix::identity(nv, nv),
        &q,
        &a,
        &vec![0.0; nv],
        &[PSDTriangleConeT(n)],
    );
    let x = smat(&r.x, n);
    let err = (&x - &want).amax();
    assert!(err < tol * want.amax(), "n = {n}: max error {err}");
}

#[test]
fn projection_onto_psd_cone() {
    // Kept small on purpose: Clarabel's KKT system carries a dense
    // n(n+1)/2-square block per PSD cone, so cost grows like n^6; the
    // multi-block dsyrk/dsyr2k paths are covered by the unit tests.
    for n in [4, 7, 12] {
        projection_case(n, 1e-6);
    }
}
