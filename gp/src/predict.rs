//! Posterior mean and latent variance, with gradient and Hessian with respect to a
//! chosen subset of the input dimensions, at one point or in batch.
//!
//! With `k* = k(X, a)`, `∂_p k*` and `∂²_pq k*` its derivatives in the query `a`,
//! `w = L⁻¹ k*`, `W_p = L⁻¹ ∂_p k*` and `v = K⁻¹ k*`:
//!
//! * `μ = m + αᵀ k*`, `∂_p μ = αᵀ ∂_p k*`, `∂²_pq μ = αᵀ ∂²_pq k*`;
//! * `σ² = k(a, a) − wᵀ w`, `∂_p σ² = −2 W_pᵀ w`,
//!   `∂²_pq σ² = −2 (vᵀ ∂²_pq k* + W_pᵀ W_q)`
//!
//! (`k(a, a)` is constant because every kernel here is stationary). Queries write into a
//! [`Workspace`] and do not allocate once it is sized.

use crate::error::{GpError, Result, check_finite};
use crate::gp::GaussianProcess;
use crate::kernel::{Node, Radial, radial_coefficients};

/// Reusable buffers for queries of one GP with derivatives in fixed input dimensions.
#[derive(Clone, Debug)]
pub struct Workspace {
    dims: Vec<usize>,
    input_dim: usize,
    query: Vec<f64>,
    /// Per training point `[k, ∇k, ∇²k]` (stride `1 + m + m²`).
    kd: Vec<f64>,
    scratch: Vec<f64>,
    /// `[w, W_0, ..., W_{m−1}]`, each of length n.
    w: Vec<f64>,
    mean_gradient: Vec<f64>,
    mean_hessian: Vec<f64>,
    variance_gradient: Vec<f64>,
    variance_hessian: Vec<f64>,
}

/// A value with its gradient and Hessian (row-major `m × m`) in the workspace's dims.
#[derive(Clone, Copy, Debug)]
pub struct Derivatives<'w> {
    /// The value.
    pub value: f64,
    /// The gradient, one entry per derivative dimension.
    pub gradient: &'w [f64],
    /// The Hessian, row-major.
    pub hessian: &'w [f64],
}

/// Posterior mean and latent variance with their derivatives.
#[derive(Clone, Copy, Debug)]
pub struct PosteriorDerivatives<'w> {
    /// `μ` with gradient and Hessian.
    pub mean: Derivatives<'w>,
    /// Latent (noise-free) `σ²` with gradient and Hessian. Not clamped: it can be a
    /// rounding error below zero at a training point with tiny noise.
    pub variance: Derivatives<'w>,
}

impl Workspace {
    /// The derivative dimensions.
    #[must_use]
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    /// Grows the buffers for `n` training points and a kernel needing `scratch`
    /// scratch (only allocates when a GP outgrows the workspace, e.g. a workspace
    /// shared with a GP of a deeper kernel tree).
    fn ensure(&mut self, n: usize, scratch: usize) {
        if self.scratch.len() < scratch {
            self.scratch.resize(scratch, 0.0);
        }
        let m = self.dims.len();
        let s = 1 + m + m * m;
        if self.kd.len() < n * s {
            self.kd.resize(n * s, 0.0);
        }
        if self.w.len() < n * (1 + m) {
            self.w.resize(n * (1 + m), 0.0);
        }
    }
}

impl GaussianProcess {
    /// A workspace for queries with derivatives with respect to the input dimensions
    /// `dims` (e.g. `&[0, 1]` for the position `q` of `a = [qx, qy, t_w]`).
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0, 0.0], vec![1.0, 0.5]], &[0.3, 0.1]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0]), data).build().unwrap();
    /// let mut ws = gp.workspace(&[0]).unwrap();
    /// let d = gp.mean_derivatives(&[0.5, 0.2], &mut ws).unwrap();
    /// assert_eq!((d.gradient.len(), d.hessian.len()), (1, 1));
    /// ```
    ///
    /// # Errors
    /// [`GpError::Invalid`] naming `dims[i]` if a dimension is out of range or repeated.
    pub fn workspace(&self, dims: &[usize]) -> Result<Workspace> {
        for (i, &d) in dims.iter().enumerate() {
            if d >= self.input_dim || dims[..i].contains(&d) {
                return Err(GpError::Invalid {
                    field: format!("dims[{i}]"),
                    reason: format!(
                        "dimension {d} out of range or repeated ({}-dimensional inputs)",
                        self.input_dim
                    ),
                });
            }
        }
        let m = dims.len();
        let mut ws = Workspace {
            dims: dims.to_vec(),
            input_dim: self.input_dim,
            query: vec![0.0; self.input_dim],
            kd: Vec::new(),
            scratch: vec![0.0; self.fast.deriv_scratch_len(m)],
            w: Vec::new(),
            mean_gradient: vec![0.0; m],
            mean_hessian: vec![0.0; m * m],
            variance_gradient: vec![0.0; m],
            variance_hessian: vec![0.0; m * m],
        };
        ws.ensure(self.chol.n().max(self.len()), 0);
        Ok(ws)
    }

    fn load_query(&self, a: &[f64], ws: &mut Workspace) -> Result<()> {
        if ws.input_dim != self.input_dim {
            return Err(GpError::Dimension {
                field: "workspace".into(),
                expected: self.input_dim,
                got: ws.input_dim,
            });
        }
        if a.len() != self.input_dim {
            return Err(GpError::Dimension {
                field: "query".into(),
                expected: self.input_dim,
                got: a.len(),
            });
        }
        check_finite("query", a)?;
        ws.query.copy_from_slice(a);
        if let Some(p) = self.input_period {
            ws.query[p.dim] = ws.query[p.dim].rem_euclid(p.period);
        }
        ws.ensure(self.len(), self.fast.deriv_scratch_len(ws.dims.len()));
        Ok(())
    }

    /// Posterior mean `μ(a) = m + k(a, X) α`.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.5]), data).build().unwrap();
    /// let mut ws = gp.workspace(&[]).unwrap();
    /// assert!((gp.mean(&[1.0], &mut ws).unwrap() - 1.0).abs() < 1e-3);
    /// ```
    ///
    /// # Errors
    /// [`GpError::Dimension`] / [`GpError::NonFinite`] for a bad query.
    pub fn mean(&self, a: &[f64], ws: &mut Workspace) -> Result<f64> {
        self.load_query(a, ws)?;
        let q = &ws.query;
        let (scale, inner) = self.fast.split_scale();
        if let Node::Radial { kind, inv_ls2, .. } = inner
            && let Some(sum) = fixed::radial_mean(
                *kind,
                inv_ls2,
                &self.inputs,
                &self.alpha,
                q,
                &[],
                &mut [],
                &mut [],
            )
        {
            return Ok(self.mean_value + scale * sum);
        }
        let mut sum = 0.0;
        for (x, &al) in self.inputs.chunks_exact(self.input_dim).zip(&self.alpha) {
            sum += al * inner.value(q, x);
        }
        Ok(self.mean_value + scale * sum)
    }

    /// Posterior mean and latent variance `(μ(a), σ²(a))`.
    ///
    /// # Errors
    /// [`GpError::Dimension`] / [`GpError::NonFinite`] for a bad query.
    pub fn mean_and_variance(&self, a: &[f64], ws: &mut Workspace) -> Result<(f64, f64)> {
        self.load_query(a, ws)?;
        let n = self.len();
        let q = &ws.query;
        let w = &mut ws.w[..n];
        let mut mu = self.mean_value;
        for (i, (wi, &al)) in w.iter_mut().zip(&self.alpha).enumerate() {
            let k = self.fast.value(q, self.x(i));
            *wi = k;
            mu += al * k;
        }
        self.chol.solve_lower(w);
        let kaa = self.fast.value(q, q);
        let var = kaa - w.iter().map(|x| x * x).sum::<f64>();
        Ok((mu, var))
    }

    /// Posterior mean with its gradient and Hessian in the workspace's dimensions.
    ///
    /// # Errors
    /// [`GpError::Dimension`] / [`GpError::NonFinite`] for a bad query.
    pub fn mean_derivatives<'w>(
        &self,
        a: &[f64],
        ws: &'w mut Workspace,
    ) -> Result<Derivatives<'w>> {
        self.load_query(a, ws)?;
        let m = ws.dims.len();
        let s = 1 + m + m * m;
        let Workspace {
            dims,
            query,
            kd,
            scratch,
            mean_gradient,
            mean_hessian,
            ..
        } = ws;
        let kd = &mut kd[..s];
        // A top-level scale (c · SE) multiplies the sums once at the end.
        let (scale, inner) = self.fast.split_scale();
        let mut sum = 0.0;
        mean_gradient.fill(0.0);
        mean_hessian.fill(0.0);
        if let Node::Radial { kind, inv_ls2, .. } = inner
            && let Some(v) = fixed::radial_mean(
                *kind,
                inv_ls2,
                &self.inputs,
                &self.alpha,
                query,
                dims,
                mean_gradient,
                mean_hessian,
            )
        {
            sum = v;
        } else if let Node::Radial {
            kind,
            inv_ls2,
            active,
        } = inner
        {
            // Radial fast path: Σ α_i ∇²k_i = Σ α_i ψ_i u_i u_iᵀ − diag(1/ℓ²) Σ α_i φ_i,
            // with u_i = (a − x_i)/ℓ² in the derivative dims (kept in kd[..m]).
            let u = &mut kd[..m];
            let mut sum_phi = 0.0;
            for (x, &al) in self.inputs.chunks_exact(self.input_dim).zip(&self.alpha) {
                let mut r2 = 0.0;
                for &j in active {
                    let d = query[j] - x[j];
                    r2 += d * d * inv_ls2[j];
                }
                let (k, phi, psi) = radial_coefficients(*kind, r2);
                sum += al * k;
                sum_phi += al * phi;
                for (up, &j) in u.iter_mut().zip(dims.iter()) {
                    *up = (query[j] - x[j]) * inv_ls2[j];
                }
                let (aphi, apsi) = (al * phi, al * psi);
                for (p, &up) in u.iter().enumerate() {
                    mean_gradient[p] -= aphi * up;
                    let row = &mut mean_hessian[p * m..p * m + m];
                    let c = apsi * up;
                    for (h, &uq) in row[p..].iter_mut().zip(&u[p..]) {
                        *h += c * uq;
                    }
                }
            }
            for (p, &jp) in dims.iter().enumerate() {
                mean_hessian[p * m + p] -= sum_phi * inv_ls2[jp];
                for q in 0..p {
                    mean_hessian[p * m + q] = mean_hessian[q * m + p];
                }
            }
        } else {
            self.mean_derivatives_general(
                inner,
                query,
                dims,
                kd,
                scratch,
                mean_gradient,
                mean_hessian,
                &mut sum,
            );
        }
        for v in mean_gradient.iter_mut().chain(mean_hessian.iter_mut()) {
            *v *= scale;
        }
        Ok(Derivatives {
            value: self.mean_value + scale * sum,
            gradient: mean_gradient,
            hessian: mean_hessian,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn mean_derivatives_general(
        &self,
        inner: &Node,
        query: &[f64],
        dims: &[usize],
        kd: &mut [f64],
        scratch: &mut [f64],
        mean_gradient: &mut [f64],
        mean_hessian: &mut [f64],
        sum: &mut f64,
    ) {
        let m = dims.len();
        for (x, &al) in self.inputs.chunks_exact(self.input_dim).zip(&self.alpha) {
            inner.input_derivatives(query, x, dims, kd, scratch);
            *sum += al * kd[0];
            for (g, &k) in mean_gradient.iter_mut().zip(&kd[1..1 + m]) {
                *g += al * k;
            }
            for (h, &k) in mean_hessian.iter_mut().zip(&kd[1 + m..]) {
                *h += al * k;
            }
        }
    }

    /// Posterior mean and latent variance with gradients and Hessians in the
    /// workspace's dimensions.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0, 0.0], vec![1.0, 0.5]], &[0.3, 0.1]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0]), data).build().unwrap();
    /// let mut ws = gp.workspace(&[0, 1]).unwrap();
    /// let p = gp.posterior_derivatives(&[0.5, 0.2], &mut ws).unwrap();
    /// assert!(p.variance.value > 0.0 && p.variance.hessian.len() == 4);
    /// ```
    ///
    /// # Errors
    /// [`GpError::Dimension`] / [`GpError::NonFinite`] for a bad query.
    pub fn posterior_derivatives<'w>(
        &self,
        a: &[f64],
        ws: &'w mut Workspace,
    ) -> Result<PosteriorDerivatives<'w>> {
        self.load_query(a, ws)?;
        let n = self.len();
        let m = ws.dims.len();
        let s = 1 + m + m * m;
        let Workspace {
            dims,
            query,
            kd,
            scratch,
            w,
            mean_gradient,
            mean_hessian,
            variance_gradient,
            variance_hessian,
            ..
        } = ws;
        let kd = &mut kd[..n * s];
        let w = &mut w[..n * (1 + m)];
        mean_gradient.fill(0.0);
        mean_hessian.fill(0.0);
        let (scale, inner) = self.fast.split_scale();
        let radial = match inner {
            Node::Radial {
                kind,
                inv_ls2,
                active,
            } if m > 0 => Some(RadialLeaf {
                kind: *kind,
                inv_ls2: inv_ls2.as_slice(),
                active: active.as_slice(),
            }),
            _ => None,
        };
        let mu = if let Some(leaf) = radial {
            self.posterior_mean_radial(leaf, scale, dims, query, kd, w, mean_gradient, mean_hessian)
        } else {
            self.posterior_mean_general(dims, query, kd, scratch, w, mean_gradient, mean_hessian)
        };
        self.chol.solve_lower_multi(w, 1 + m);
        let kaa = self.fast.value(query, query);
        let (w0, wp) = w.split_at_mut(n);
        let var = variance_first_order(kaa, w0, wp, m, variance_gradient, variance_hessian);
        // v = K⁻¹ k* = L⁻ᵀ w, then add vᵀ ∂²k*.
        self.chol.solve_upper(w0);
        if let Some(leaf) = radial {
            add_curvature_radial(leaf.inv_ls2, dims, kd, w0, variance_hessian);
        } else {
            add_curvature_general(m, kd, w0, variance_hessian);
        }
        for h in variance_hessian.iter_mut() {
            *h *= -2.0;
        }
        Ok(PosteriorDerivatives {
            mean: Derivatives {
                value: mu,
                gradient: mean_gradient,
                hessian: mean_hessian,
            },
            variance: Derivatives {
                value: var,
                gradient: variance_gradient,
                hessian: variance_hessian,
            },
        })
    }

    /// The posterior mean's radial fast path, for `k = c κ(r²)` with
    /// `r² = Σ_j (a_j − x_j)²/ℓ_j²` (`c = scale`): with `u = (a − x)/ℓ²` and
    /// `(k, φ, ψ)` from [`radial_coefficients`], `∂k* = −cφ u` and
    /// `∂²k* = cψ u uᵀ − cφ diag(1/ℓ²)`. Accumulates `∂μ = αᵀ∂k*` and `∂²μ = αᵀ∂²k*`
    /// (the diagonal term once, from `Σ α cφ`) into `mean_gradient`, `mean_hessian`;
    /// stores per point `[cφ, cψ, u]` (stride `2 + m ≤ s`) in `kd` so that `∂²k*` need not
    /// be formed point by point, and the right-hand sides `[k*, ∂_p k*]` in `w`.
    /// Returns `μ = m + αᵀk*`.
    #[allow(clippy::too_many_arguments)]
    fn posterior_mean_radial(
        &self,
        leaf: RadialLeaf<'_>,
        scale: f64,
        dims: &[usize],
        query: &[f64],
        kd: &mut [f64],
        w: &mut [f64],
        mean_gradient: &mut [f64],
        mean_hessian: &mut [f64],
    ) -> f64 {
        let RadialLeaf {
            kind,
            inv_ls2,
            active,
        } = leaf;
        let n = self.len();
        let m = dims.len();
        let st = 2 + m;
        let mut mu = self.mean_value;
        let mut sum_phi = 0.0;
        for (i, (x, &al)) in self
            .inputs
            .chunks_exact(self.input_dim)
            .zip(&self.alpha)
            .enumerate()
        {
            let mut r2 = 0.0;
            for &j in active {
                let d = query[j] - x[j];
                r2 += d * d * inv_ls2[j];
            }
            let (k, phi, psi) = radial_coefficients(kind, r2);
            let (k, phi, psi) = (scale * k, scale * phi, scale * psi);
            let rec = &mut kd[i * st..(i + 1) * st];
            rec[0] = phi;
            rec[1] = psi;
            mu += al * k;
            sum_phi += al * phi;
            w[i] = k;
            for (p, &j) in dims.iter().enumerate() {
                let u = (query[j] - x[j]) * inv_ls2[j];
                rec[2 + p] = u;
                w[(p + 1) * n + i] = -phi * u;
                mean_gradient[p] -= al * phi * u;
            }
            let u = &rec[2..];
            for p in 0..m {
                let c = al * psi * u[p];
                for q in p..m {
                    mean_hessian[p * m + q] += c * u[q];
                }
            }
        }
        for (p, &jp) in dims.iter().enumerate() {
            mean_hessian[p * m + p] -= sum_phi * inv_ls2[jp];
            for q in 0..p {
                mean_hessian[p * m + q] = mean_hessian[q * m + p];
            }
        }
        mu
    }

    /// The posterior mean for any kernel: per point `[k*, ∂k*, ∂²k*]` into `kd` (stride
    /// `s = 1 + m + m²`), `∂μ = αᵀ∂k*` and `∂²μ = αᵀ∂²k*` into `mean_gradient`,
    /// `mean_hessian`, and the right-hand sides `[k*, ∂_p k*]` into `w`. Returns
    /// `μ = m + αᵀk*`.
    #[allow(clippy::too_many_arguments)]
    fn posterior_mean_general(
        &self,
        dims: &[usize],
        query: &[f64],
        kd: &mut [f64],
        scratch: &mut [f64],
        w: &mut [f64],
        mean_gradient: &mut [f64],
        mean_hessian: &mut [f64],
    ) -> f64 {
        let n = self.len();
        let m = dims.len();
        let s = 1 + m + m * m;
        let mut mu = self.mean_value;
        for (i, &al) in self.alpha.iter().enumerate() {
            let ki = &mut kd[i * s..(i + 1) * s];
            self.fast
                .input_derivatives(query, self.x(i), dims, ki, scratch);
            mu += al * ki[0];
            for (g, &k) in mean_gradient.iter_mut().zip(&ki[1..1 + m]) {
                *g += al * k;
            }
            for (h, &k) in mean_hessian.iter_mut().zip(&ki[1 + m..]) {
                *h += al * k;
            }
            // right-hand sides: k* and ∂_p k*
            for r in 0..=m {
                w[r * n + i] = ki[r];
            }
        }
        mu
    }
    /// Posterior means (and, if `variances` is given, latent variances) at the rows of
    /// `points` (row-major, `n_q × input_dim`).
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.5]), data).build().unwrap();
    /// let mut ws = gp.workspace(&[]).unwrap();
    /// let (mut mu, mut var) = (vec![0.0; 3], vec![0.0; 3]);
    /// gp.predict_batch(&[0.0, 0.5, 1.0], &mut mu, Some(&mut var), &mut ws).unwrap();
    /// assert!(var[1] > var[0]);
    /// ```
    ///
    /// # Errors
    /// [`GpError::Dimension`] if the slices disagree; query errors.
    pub fn predict_batch(
        &self,
        points: &[f64],
        means: &mut [f64],
        mut variances: Option<&mut [f64]>,
        ws: &mut Workspace,
    ) -> Result<()> {
        let nq = self.check_batch(points, means.len())?;
        if let Some(v) = variances.as_deref() {
            check_batch_len("variances", v.len(), nq)?;
        }
        for (i, a) in points.chunks_exact(self.input_dim).enumerate() {
            match variances.as_deref_mut() {
                Some(v) => {
                    let (mu, var) = self.mean_and_variance(a, ws)?;
                    means[i] = mu;
                    v[i] = var;
                }
                None => means[i] = self.mean(a, ws)?,
            }
        }
        Ok(())
    }

    /// Batch [`GaussianProcess::posterior_derivatives`]: for query `i`, writes the mean
    /// to `mean[i]`, its gradient to `mean_gradient[i·m..]`, its Hessian to
    /// `mean_hessian[i·m²..]`, and the same for the variance.
    ///
    /// # Errors
    /// [`GpError::Dimension`] naming the output slice of the wrong length; query errors.
    pub fn posterior_derivatives_batch(
        &self,
        points: &[f64],
        ws: &mut Workspace,
        out: BatchDerivatives<'_>,
    ) -> Result<()> {
        let m = ws.dims.len();
        let nq = self.check_batch(points, out.mean.len())?;
        check_batch_len("mean_gradient", out.mean_gradient.len(), nq * m)?;
        check_batch_len("mean_hessian", out.mean_hessian.len(), nq * m * m)?;
        check_batch_len("variance", out.variance.len(), nq)?;
        check_batch_len("variance_gradient", out.variance_gradient.len(), nq * m)?;
        check_batch_len("variance_hessian", out.variance_hessian.len(), nq * m * m)?;
        for (i, a) in points.chunks_exact(self.input_dim).enumerate() {
            let p = self.posterior_derivatives(a, ws)?;
            out.mean[i] = p.mean.value;
            out.mean_gradient[i * m..(i + 1) * m].copy_from_slice(p.mean.gradient);
            out.mean_hessian[i * m * m..(i + 1) * m * m].copy_from_slice(p.mean.hessian);
            out.variance[i] = p.variance.value;
            out.variance_gradient[i * m..(i + 1) * m].copy_from_slice(p.variance.gradient);
            out.variance_hessian[i * m * m..(i + 1) * m * m].copy_from_slice(p.variance.hessian);
        }
        Ok(())
    }

    fn check_batch(&self, points: &[f64], n_out: usize) -> Result<usize> {
        if !points.len().is_multiple_of(self.input_dim) {
            return Err(GpError::Dimension {
                field: "points".into(),
                expected: (points.len() / self.input_dim + 1) * self.input_dim,
                got: points.len(),
            });
        }
        let nq = points.len() / self.input_dim;
        check_batch_len("means", n_out, nq)?;
        Ok(nq)
    }
}

/// A radial leaf of the kernel (under its scale), as the fast paths read it.
#[derive(Clone, Copy, Debug)]
struct RadialLeaf<'a> {
    kind: Radial,
    /// `1/ℓ_j²` for every input dimension.
    inv_ls2: &'a [f64],
    /// The active dimensions.
    active: &'a [usize],
}

/// From `w = L⁻¹ k*` (`w0`) and `W_p = L⁻¹ ∂_p k*` (`wp`, `m` blocks of `n`): the
/// gradient `∂_p σ² = −2 W_pᵀ w` and the first part `W_pᵀ W_q` of the Hessian (before
/// the factor −2). Returns `σ² = k(a, a) − wᵀw` (`kaa = k(a, a)`).
fn variance_first_order(
    kaa: f64,
    w0: &[f64],
    wp: &[f64],
    m: usize,
    variance_gradient: &mut [f64],
    variance_hessian: &mut [f64],
) -> f64 {
    let n = w0.len();
    let var = kaa - w0.iter().map(|x| x * x).sum::<f64>();
    for (p, g) in variance_gradient.iter_mut().enumerate() {
        let wpp = &wp[p * n..(p + 1) * n];
        *g = -2.0 * wpp.iter().zip(w0.iter()).map(|(a, b)| a * b).sum::<f64>();
    }
    for p in 0..m {
        for q in p..m {
            let a = &wp[p * n..(p + 1) * n];
            let b = &wp[q * n..(q + 1) * n];
            let h = a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
            variance_hessian[p * m + q] = h;
            variance_hessian[q * m + p] = h;
        }
    }
    var
}

/// Adds `vᵀ ∂²k*` (`v = K⁻¹ k*`) to `variance_hessian` on the radial fast path, from the
/// per-point `[cφ, cψ, u]` in `kd`: `Σ_i v_i cψ_i u_i u_iᵀ − (Σ_i v_i cφ_i) diag(1/ℓ²)`.
fn add_curvature_radial(
    inv_ls2: &[f64],
    dims: &[usize],
    kd: &[f64],
    v: &[f64],
    variance_hessian: &mut [f64],
) {
    let m = dims.len();
    let st = 2 + m;
    let mut sum_vphi = 0.0;
    for (i, &vi) in v.iter().enumerate() {
        let rec = &kd[i * st..(i + 1) * st];
        sum_vphi += vi * rec[0];
        let u = &rec[2..];
        for p in 0..m {
            let c = vi * rec[1] * u[p];
            for q in p..m {
                variance_hessian[p * m + q] += c * u[q];
            }
        }
    }
    for (p, &jp) in dims.iter().enumerate() {
        variance_hessian[p * m + p] -= sum_vphi * inv_ls2[jp];
        for q in 0..p {
            variance_hessian[p * m + q] = variance_hessian[q * m + p];
        }
    }
}

/// Adds `vᵀ ∂²k*` (`v = K⁻¹ k*`) to `variance_hessian` from the per-point `∂²k*` stored
/// in `kd` (stride `1 + m + m²`).
fn add_curvature_general(m: usize, kd: &[f64], v: &[f64], variance_hessian: &mut [f64]) {
    let s = 1 + m + m * m;
    for (i, &vi) in v.iter().enumerate() {
        let hi = &kd[i * s + 1 + m..(i + 1) * s];
        for (h, &k) in variance_hessian.iter_mut().zip(hi) {
            *h += vi * k;
        }
    }
}

fn check_batch_len(field: &str, got: usize, expected: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(GpError::Dimension {
            field: field.into(),
            expected,
            got,
        })
    }
}

/// Output slices of [`GaussianProcess::posterior_derivatives_batch`] (`n_q` queries,
/// `m` derivative dimensions; Hessians row-major).
#[derive(Debug)]
pub struct BatchDerivatives<'a> {
    /// `n_q` means.
    pub mean: &'a mut [f64],
    /// `n_q × m` mean gradients.
    pub mean_gradient: &'a mut [f64],
    /// `n_q × m²` mean Hessians.
    pub mean_hessian: &'a mut [f64],
    /// `n_q` latent variances.
    pub variance: &'a mut [f64],
    /// `n_q × m` variance gradients.
    pub variance_gradient: &'a mut [f64],
    /// `n_q × m²` variance Hessians.
    pub variance_hessian: &'a mut [f64],
}

/// Radial fast path monomorphised for small input and derivative dimensions (loops
/// unrolled, no index lookups: `1/ℓ²` is zero on a leaf's inactive dimensions).
mod fixed {
    use crate::kernel::{Radial, radial_coefficients, radial_value};

    /// `Σ α_i k(a, x_i)` and, for `m = dims.len() > 0`, the gradient and Hessian
    /// sums (see the generic path) written to `grad` / `hess`; `None` if the sizes
    /// have no monomorphised version.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn radial_mean(
        kind: Radial,
        inv_ls2: &[f64],
        inputs: &[f64],
        alpha: &[f64],
        query: &[f64],
        dims: &[usize],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        macro_rules! dispatch {
            ($(($d:literal, $m:literal)),*) => {
                match (query.len(), dims.len()) {
                    $(($d, $m) => run::<$d, $m>(kind, inv_ls2, inputs, alpha, query, dims, grad, hess),)*
                    _ => None,
                }
            };
        }
        dispatch!(
            (1, 0),
            (1, 1),
            (2, 0),
            (2, 1),
            (2, 2),
            (3, 0),
            (3, 1),
            (3, 2),
            (3, 3),
            (4, 0),
            (4, 1),
            (4, 2),
            (4, 3),
            (4, 4)
        )
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn run<const D: usize, const M: usize>(
        kind: Radial,
        inv_ls2: &[f64],
        inputs: &[f64],
        alpha: &[f64],
        query: &[f64],
        dims: &[usize],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        let q: &[f64; D] = query.first_chunk()?;
        let inv: &[f64; D] = inv_ls2.first_chunk()?;
        let dm: &[usize; M] = dims.first_chunk()?;
        if dm.iter().any(|&j| j >= D) || grad.len() < M || hess.len() < M * M {
            return None;
        }
        let inv_m: [f64; M] = std::array::from_fn(|p| inv[dm[p]]);
        let mut sum = 0.0;
        let mut sum_phi = 0.0;
        let mut g = [0.0; M];
        let mut h = [[0.0; M]; M];
        for (x, &al) in inputs.chunks_exact(D).zip(alpha) {
            let x: &[f64; D] = x.first_chunk()?;
            let mut r2 = 0.0;
            for j in 0..D {
                let d = q[j] - x[j];
                r2 += d * d * inv[j];
            }
            if M == 0 {
                sum += al * radial_value(kind, r2);
                continue;
            }
            let (k, phi, psi) = radial_coefficients(kind, r2);
            sum += al * k;
            let aphi = al * phi;
            let apsi = al * psi;
            sum_phi += aphi;
            let u: [f64; M] = std::array::from_fn(|p| (q[dm[p]] - x[dm[p]]) * inv_m[p]);
            for p in 0..M {
                g[p] -= aphi * u[p];
                let c = apsi * u[p];
                for qq in p..M {
                    h[p][qq] += c * u[qq];
                }
            }
        }
        for p in 0..M {
            grad[p] = g[p];
            for qq in 0..M {
                let v = if qq >= p { h[p][qq] } else { h[qq][p] };
                hess[p * M + qq] = v;
            }
            hess[p * M + p] -= sum_phi * inv_m[p];
        }
        Some(sum)
    }
}
