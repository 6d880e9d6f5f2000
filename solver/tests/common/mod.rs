//! Shared fixtures: a linear-quadratic OCP with a global variable, its dense QP form, and
//! independent references (discrete Riccati recursion, Clarabel).

#![allow(dead_code, clippy::unwrap_used)]

use dmpc_solver::{Bounds, OcpDims, OcpModel, Scalar};
use test_support::XorShift64;

/// `x_{k+1} = A x + B u + P p + e`; cost `½‖Qh(x − S p − x_r)‖² + ½‖Rh(u − u_r)‖²` per
/// stage, `½‖Fh(x_N − S p − x_r)‖²` terminal, `½‖Wh(p − p_r)‖²` global.
#[derive(Debug, Clone)]
pub struct Lq {
    pub n: usize,
    pub nx: usize,
    pub nu: usize,
    pub np: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub pm: Vec<f64>,
    pub e: Vec<f64>,
    pub qh: Vec<f64>,
    pub rh: Vec<f64>,
    pub fh: Vec<f64>,
    pub s: Vec<f64>,
    pub wh: Vec<f64>,
    pub xr: Vec<f64>,
    pub ur: Vec<f64>,
    pub pr: Vec<f64>,
}

fn matvec<T: Scalar>(m: &[f64], rows: usize, cols: usize, v: &[T], out: &mut [T], add: bool) {
    for i in 0..rows {
        let mut acc = if add { out[i] } else { T::zero() };
        for j in 0..cols {
            acc += v[j] * m[i * cols + j];
        }
        out[i] = acc;
    }
}

impl Lq {
    /// A random controllable-looking system; `np = 0` disables the global variable.
    pub fn random(rng: &mut XorShift64, n: usize, nx: usize, nu: usize, np: usize) -> Self {
        let mut a = rng.vec(nx * nx, -0.3, 0.3);
        for i in 0..nx {
            a[i * nx + i] += 1.0;
        }
        let diag = |rng: &mut XorShift64, k: usize, lo: f64, hi: f64| {
            let mut m = rng.vec(k * k, -0.1, 0.1);
            for i in 0..k {
                m[i * k + i] = rng.range(lo, hi);
            }
            m
        };
        Self {
            n,
            nx,
            nu,
            np,
            a,
            b: rng.vec(nx * nu, -1.0, 1.0),
            pm: rng.vec(nx * np, -0.05, 0.05),
            e: vec![0.0; nx],
            qh: diag(rng, nx, 0.5, 2.0),
            rh: diag(rng, nu, 0.3, 1.0),
            fh: diag(rng, nx, 1.0, 3.0),
            s: rng.vec(nx * np, -1.0, 1.0),
            wh: diag(rng, np, 0.2, 1.0),
            xr: vec![0.0; nx],
            ur: vec![0.0; nu],
            pr: rng.vec(np, -1.0, 1.0),
        }
    }

    fn tracking<T: Scalar>(&self, m: &[f64], x: &[T], p: &[T], r: &mut [T]) {
        let nx = self.nx;
        let mut dx = [T::zero(); 16];
        matvec(&self.s, nx, self.np, p, &mut dx[..nx], false);
        for i in 0..nx {
            dx[i] = x[i] - dx[i] - self.xr[i];
        }
        matvec(m, nx, nx, &dx[..nx], r, false);
    }
}

impl OcpModel for Lq {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.n,
            nx: self.nx,
            nu: self.nu,
            np: self.np,
            nr: self.nx + self.nu,
            nr_terminal: self.nx,
            nr_global: self.np,
            ..Default::default()
        }
    }

    fn dynamics<T: Scalar>(&self, _k: usize, x: &[T], u: &[T], p: &[T], _th: &[f64], xn: &mut [T]) {
        let nx = self.nx;
        matvec(&self.a, nx, nx, x, xn, false);
        matvec(&self.b, nx, self.nu, u, xn, true);
        matvec(&self.pm, nx, self.np, p, xn, true);
        for i in 0..nx {
            xn[i] += self.e[i];
        }
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        let nx = self.nx;
        self.tracking(&self.qh, x, p, &mut r[..nx]);
        let mut du = [T::zero(); 16];
        for i in 0..self.nu {
            du[i] = u[i] - self.ur[i];
        }
        matvec(
            &self.rh,
            self.nu,
            self.nu,
            &du[..self.nu],
            &mut r[nx..],
            false,
        );
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _th: &[f64], r: &mut [T]) {
        self.tracking(&self.fh, x, p, r);
    }

    fn global_residual<T: Scalar>(&self, p: &[T], _th: &[f64], r: &mut [T]) {
        let mut dp = [T::zero(); 16];
        for i in 0..self.np {
            dp[i] = p[i] - self.pr[i];
        }
        matvec(&self.wh, self.np, self.np, &dp[..self.np], r, false);
    }
}

/// Dense `m × n` row-major product `aᵀ a`.
fn gram(a: &[f64], m: usize, n: usize) -> Vec<f64> {
    let mut g = vec![0.0; n * n];
    for k in 0..m {
        for i in 0..n {
            let aki = a[k * n + i];
            if aki == 0.0 {
                continue;
            }
            for j in 0..n {
                g[i * n + j] += aki * a[k * n + j];
            }
        }
    }
    g
}

/// Unconstrained LQR by the discrete Riccati recursion (no global variable, zero
/// references): returns the state and input trajectories from `x0`.
pub fn riccati(lq: &Lq, x0: &[f64]) -> (Vec<f64>, Vec<f64>) {
    use nalgebra::{DMatrix, DVector};
    let (nx, nu, n) = (lq.nx, lq.nu, lq.n);
    let a = DMatrix::from_row_slice(nx, nx, &lq.a);
    let b = DMatrix::from_row_slice(nx, nu, &lq.b);
    let q = DMatrix::from_row_slice(nx, nx, &gram(&lq.qh, nx, nx));
    let r = DMatrix::from_row_slice(nu, nu, &gram(&lq.rh, nu, nu));
    let mut p = DMatrix::from_row_slice(nx, nx, &gram(&lq.fh, nx, nx));
    let mut gains = vec![DMatrix::zeros(nu, nx); n];
    for k in (0..n).rev() {
        let s = &r + b.transpose() * &p * &b;
        let k_gain = s
            .clone()
            .lu()
            .solve(&(b.transpose() * &p * &a))
            .expect("R + BᵀPB invertible");
        p = &q + a.transpose() * &p * (&a - &b * &k_gain);
        p = (&p + p.transpose()) * 0.5;
        gains[k] = k_gain;
    }
    let mut xs = x0.to_vec();
    let mut us = Vec::new();
    let mut x = DVector::from_column_slice(x0);
    for gain in &gains {
        let u = -(gain * &x);
        x = &a * &x + &b * &u;
        us.extend(u.iter());
        xs.extend(x.iter());
    }
    (xs, us)
}

/// The LQ OCP as one dense QP in `v = (x_1..x_N, u_0..u_{N-1}, p)` solved by Clarabel:
/// the cost is built from the (affine) residuals evaluated on unit vectors.
pub fn clarabel_reference(lq: &Lq, bounds: &Bounds, x0: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (x, u, p, _) = clarabel_reference_with_status(lq, bounds, x0);
    (x, u, p)
}

/// [`clarabel_reference`] and whether Clarabel found the QP feasible and solved it.
pub fn clarabel_reference_with_status(
    lq: &Lq,
    bounds: &Bounds,
    x0: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>, bool) {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};
    let (nx, nu, np, n) = (lq.nx, lq.nu, lq.np, lq.n);
    let nv = n * nx + n * nu + np;
    let xi = |k: usize| (k - 1) * nx; // k >= 1
    let ui = |k: usize| n * nx + k * nu;
    let pi = n * nx + n * nu;
    // Residual rows r = F v + f, built by evaluating each residual block.
    let mut f_rows: Vec<Vec<f64>> = Vec::new();
    let mut f_const: Vec<f64> = Vec::new();
    let unpack = |v: &[f64], k: usize| -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let x = if k == 0 {
            x0.to_vec()
        } else {
            v[xi(k)..xi(k) + nx].to_vec()
        };
        let u = if k < n {
            v[ui(k)..ui(k) + nu].to_vec()
        } else {
            vec![]
        };
        (x, u, v[pi..pi + np].to_vec())
    };
    let mut add_block = |m: usize, eval: &dyn Fn(&[f64], &mut [f64])| {
        let zero = vec![0.0; nv];
        let mut r0 = vec![0.0; m];
        eval(&zero, &mut r0);
        let mut cols = vec![vec![0.0; m]; nv];
        for (j, col) in cols.iter_mut().enumerate() {
            let mut e = vec![0.0; nv];
            e[j] = 1.0;
            eval(&e, col);
            for i in 0..m {
                col[i] -= r0[i];
            }
        }
        for i in 0..m {
            f_rows.push((0..nv).map(|j| cols[j][i]).collect());
            f_const.push(r0[i]);
        }
    };
    for k in 0..n {
        add_block(nx + nu, &|v, r| {
            let (x, u, p) = unpack(v, k);
            lq.stage_residual(k, &x, &u, &p, &[], r);
        });
    }
    add_block(nx, &|v, r| {
        let (x, _, p) = unpack(v, n);
        lq.terminal_residual(&x, &p, &[], r);
    });
    add_block(np, &|v, r| {
        let (_, _, p) = unpack(v, n);
        lq.global_residual(&p, &[], r);
    });
    let m_r = f_rows.len();
    let flat: Vec<f64> = f_rows.iter().flatten().copied().collect();
    let pmat = gram(&flat, m_r, nv);
    let mut q = vec![0.0; nv];
    for (row, c) in f_rows.iter().zip(&f_const) {
        for j in 0..nv {
            q[j] += row[j] * c;
        }
    }
    // Equalities x_{k+1} − A x_k − B u_k − P p = e (+ A x0 at k = 0), then boxes.
    let mut a_rows: Vec<Vec<f64>> = Vec::new();
    let mut b_vec = Vec::new();
    for k in 0..n {
        for i in 0..nx {
            let mut row = vec![0.0; nv];
            row[xi(k + 1) + i] = 1.0;
            let mut rhs = lq.e[i];
            for j in 0..nx {
                if k == 0 {
                    rhs += lq.a[i * nx + j] * x0[j];
                } else {
                    row[xi(k) + j] -= lq.a[i * nx + j];
                }
            }
            for j in 0..nu {
                row[ui(k) + j] -= lq.b[i * nu + j];
            }
            for j in 0..np {
                row[pi + j] -= lq.pm[i * np + j];
            }
            a_rows.push(row);
            b_vec.push(rhs);
        }
    }
    let n_eq = a_rows.len();
    let add_box = |idx: usize, lo: f64, hi: f64, rows: &mut Vec<Vec<f64>>, b: &mut Vec<f64>| {
        if hi.is_finite() {
            let mut row = vec![0.0; nv];
            row[idx] = 1.0;
            rows.push(row);
            b.push(hi);
        }
        if lo.is_finite() {
            let mut row = vec![0.0; nv];
            row[idx] = -1.0;
            rows.push(row);
            b.push(-lo);
        }
    };
    for k in 1..=n {
        for i in 0..nx {
            add_box(
                xi(k) + i,
                bounds.x_lb[k][i],
                bounds.x_ub[k][i],
                &mut a_rows,
                &mut b_vec,
            );
        }
    }
    for k in 0..n {
        for i in 0..nu {
            add_box(
                ui(k) + i,
                bounds.u_lb[k][i],
                bounds.u_ub[k][i],
                &mut a_rows,
                &mut b_vec,
            );
        }
    }
    for i in 0..np {
        add_box(
            pi + i,
            bounds.p_lb[i],
            bounds.p_ub[i],
            &mut a_rows,
            &mut b_vec,
        );
    }
    let n_ineq = a_rows.len() - n_eq;
    let to_csc = |rows: &[Vec<f64>], ncols: usize, upper_only: bool| {
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for j in 0..ncols {
            for (i, row) in rows.iter().enumerate() {
                if upper_only && i > j {
                    continue;
                }
                if row[j] != 0.0 {
                    rowval.push(i);
                    nzval.push(row[j]);
                }
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(rows.len(), ncols, colptr, rowval, nzval)
    };
    let p_rows: Vec<Vec<f64>> = (0..nv)
        .map(|i| pmat[i * nv..(i + 1) * nv].to_vec())
        .collect();
    let p_csc = to_csc(&p_rows, nv, true);
    let a_csc = to_csc(&a_rows, nv, false);
    let cones = [
        SupportedConeT::ZeroConeT(n_eq),
        SupportedConeT::NonnegativeConeT(n_ineq),
    ];
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-14,
        tol_gap_rel: 1e-14,
        tol_feas: 1e-14,
        tol_ktratio: 1e-12,
        iterative_refinement_reltol: 1e-15,
        iterative_refinement_abstol: 1e-15,
        iterative_refinement_max_iter: 20,
        max_iter: 200,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p_csc, &q, &a_csc, &b_vec, &cones, settings).expect("clarabel set-up");
    solver.solve();
    let solved = matches!(
        solver.solution.status,
        clarabel::solver::SolverStatus::Solved
    );
    let v = solver.solution.x.clone();
    let mut xs = x0.to_vec();
    xs.extend_from_slice(&v[..n * nx]);
    (
        xs,
        v[n * nx..n * nx + n * nu].to_vec(),
        v[pi..].to_vec(),
        solved,
    )
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}
