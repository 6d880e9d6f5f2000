//! Layout of the KKT unknowns and assembly of the matrix into a pattern fixed at set-up.
//!
//! The matrix is
//!
//! ```text
//! K = [ H + CᵀΣC + ρI    Eᵀ ]
//!     [ E               −δI ]
//! ```
//!
//! with `H` the Lagrangian Hessian (stage blocks over `z_k = (x_k, u_k, p)`), `E` the
//! linearised dynamics `A_k dx_k + B_k du_k + P_k dp − dx_{k+1}`, `C` the inequality rows
//! and `Σ = S⁻¹Z` the interior-point scaling. Only the lower triangle is stored.
//!
//! One function, [`KktLayout::assemble`], pushes every entry in a fixed order. At set-up
//! the pushes record the pattern; afterwards each push adds its value to a precomputed
//! slot, so the pattern and the values can never disagree.

use crate::functions::StageEval;
use crate::problem::OcpDims;

/// Positions of each block of unknowns in the KKT vector.
#[derive(Debug, Clone)]
pub struct KktLayout {
    /// Problem sizes.
    pub dims: OcpDims,
    /// Number of KKT unknowns.
    pub n: usize,
    /// Position of `u_k`, `k = 0..N`.
    pub pos_u: Vec<usize>,
    /// Position of `x_k`, `k = 1..=N` (entry 0 unused: `x_0` is fixed).
    pub pos_x: Vec<usize>,
    /// Position of `λ_k` (multiplier of `x_k = f_{k-1}`), `k = 1..=N` (entry 0 unused).
    pub pos_lam: Vec<usize>,
    /// Position of `p`.
    pub pos_p: usize,
    /// +1 for primal, −1 for dual unknowns.
    pub signs: Vec<i8>,
    /// For each stage (`0..N` path, `N` terminal, `N + 1` global): `(local index in z, KKT
    /// position)` of every variable that is a decision variable of that stage.
    pub zmaps: Vec<Vec<(usize, usize)>>,
}

impl KktLayout {
    /// Lays out the unknowns of a problem with `dims`.
    #[must_use]
    pub fn new(dims: OcpDims) -> Self {
        let (n_stages, nx, nu, np) = (dims.horizon, dims.nx, dims.nu, dims.np);
        let mut pos_u = vec![0; n_stages];
        let mut pos_x = vec![usize::MAX; n_stages + 1];
        let mut pos_lam = vec![usize::MAX; n_stages + 1];
        let mut signs = Vec::new();
        let mut next = 0;
        for k in 0..n_stages {
            if k > 0 {
                pos_lam[k] = next;
                next += nx;
                signs.extend(std::iter::repeat_n(-1i8, nx));
                pos_x[k] = next;
                next += nx;
                signs.extend(std::iter::repeat_n(1i8, nx));
            }
            pos_u[k] = next;
            next += nu;
            signs.extend(std::iter::repeat_n(1i8, nu));
        }
        pos_lam[n_stages] = next;
        next += nx;
        signs.extend(std::iter::repeat_n(-1i8, nx));
        pos_x[n_stages] = next;
        next += nx;
        signs.extend(std::iter::repeat_n(1i8, nx));
        let pos_p = next;
        next += np;
        signs.extend(std::iter::repeat_n(1i8, np));

        let mut zmaps = Vec::with_capacity(n_stages + 2);
        let p_map =
            |m: &mut Vec<(usize, usize)>| m.extend((0..np).map(|i| (nx + nu + i, pos_p + i)));
        for k in 0..n_stages {
            let mut m = Vec::new();
            if k > 0 {
                m.extend((0..nx).map(|i| (i, pos_x[k] + i)));
            }
            m.extend((0..nu).map(|i| (nx + i, pos_u[k] + i)));
            p_map(&mut m);
            zmaps.push(m);
        }
        let mut m: Vec<(usize, usize)> = (0..nx).map(|i| (i, pos_x[n_stages] + i)).collect();
        p_map(&mut m);
        zmaps.push(m);
        let mut m = Vec::new();
        p_map(&mut m);
        zmaps.push(m);
        Self {
            dims,
            n: next,
            pos_u,
            pos_x,
            pos_lam,
            pos_p,
            signs,
            zmaps,
        }
    }

    /// Number of primal unknowns.
    #[must_use]
    pub fn n_primal(&self) -> usize {
        self.signs.iter().filter(|&&s| s > 0).count()
    }

    /// Pushes every lower-triangle entry of `K` in the fixed order, given the condensed
    /// stage Hessians `hc[s]` (`nz × nz`, row-major, including `CᵀΣC` of the stage's
    /// general inequalities), the stage evaluations (for the dynamics Jacobians) and the
    /// diagonal `diag` (`ρ + Σ_box` on primal, `−δ` on dual unknowns).
    pub fn assemble(
        &self,
        hc: &[Vec<f64>],
        evals: &[StageEval],
        diag: &[f64],
        sink: &mut impl Sink,
    ) {
        let (n_stages, nx) = (self.dims.horizon, self.dims.nx);
        let nz = self.dims.nz();
        for (s, zmap) in self.zmaps.iter().enumerate() {
            let h = &hc[s];
            for (ia, &(a, pa)) in zmap.iter().enumerate() {
                for &(b, pb) in &zmap[ia..] {
                    sink.push(pa.max(pb), pa.min(pb), h[a * nz + b]);
                }
            }
        }
        for (i, &d) in diag.iter().enumerate() {
            sink.push(i, i, d);
        }
        for k in 0..n_stages {
            let row0 = self.pos_lam[k + 1];
            let jac = &evals[k].jac_f;
            for j in 0..nx {
                for &(a, pa) in &self.zmaps[k] {
                    let r = row0 + j;
                    sink.push(r.max(pa), r.min(pa), jac[j * nz + a]);
                }
                let r = row0 + j;
                let c = self.pos_x[k + 1] + j;
                sink.push(r.max(c), r.min(c), -1.0);
            }
        }
    }
}

/// The KKT matrix given by its pieces rather than by assembled values: what a
/// structure-exploiting backend reads directly (see [`super::KktFactor::factor_parts`]).
#[derive(Debug, Clone, Copy)]
pub struct KktParts<'a> {
    /// Layout of the unknowns.
    pub layout: &'a KktLayout,
    /// The fixed pattern (for backends that factor assembled values).
    pub pattern: &'a KktPattern,
    /// Condensed stage Hessians, `nz × nz` row-major (the stage Hessian plus `CᵀΣC` of the
    /// stage's general inequalities); only their upper triangles are read.
    pub hc: &'a [Vec<f64>],
    /// Stage evaluations (the dynamics Jacobians).
    pub evals: &'a [StageEval],
    /// Diagonal `ρ + shift + Σ_box` on primal, `−δ` on dual unknowns.
    pub diag: &'a [f64],
}

impl KktLayout {
    /// `out = [H Eᵀ; E 0] v`, the KKT matrix without its diagonal term, computed stage by
    /// stage from the blocks: `hess(s)` is stage `s`'s Hessian (`nz × nz` row-major, read
    /// in full rows: it must be symmetric, see [`symmetrize`]), `evals[k].jac_f` the
    /// dynamics Jacobians. `scratch` holds at least `2 nz` entries.
    pub fn mul_blocks<'h>(
        &self,
        hess: impl Fn(usize) -> &'h [f64],
        evals: &[StageEval],
        v: &[f64],
        out: &mut [f64],
        scratch: &mut [f64],
    ) {
        let nz = self.dims.nz();
        self.mul_blocks_with(
            |s, zmap, vz, hz| {
                let h = hess(s);
                for &(a, _) in zmap {
                    hz[a] = super::dense::dot(&h[a * nz..(a + 1) * nz], vz);
                }
            },
            evals,
            v,
            out,
            scratch,
        );
    }

    /// [`Self::mul_blocks`] with the Hessian product given as `hmul(s, zmap, vz, hz)`,
    /// which must write `hz[a] = (H_s vz)[a]` for every `(a, _)` of `zmap` (`vz` is zero
    /// outside `zmap`): e.g. a product over the stored nonzeros of a sparse `H_s`.
    #[inline(always)]
    pub fn mul_blocks_with(
        &self,
        mut hmul: impl FnMut(usize, &[(usize, usize)], &[f64], &mut [f64]),
        evals: &[StageEval],
        v: &[f64],
        out: &mut [f64],
        scratch: &mut [f64],
    ) {
        let (n_stages, nx) = (self.dims.horizon, self.dims.nx);
        let nz = self.dims.nz();
        let (vz, rest) = scratch.split_at_mut(nz);
        let hz = &mut rest[..nz];
        out.fill(0.0);
        for (s, zmap) in self.zmaps.iter().enumerate() {
            vz.fill(0.0);
            for &(a, pa) in zmap {
                vz[a] = v[pa];
            }
            hmul(s, zmap, vz, hz);
            if s < n_stages {
                // Dynamics rows λ_{k+1}: J vz − x_{k+1}; columns: Jᵀ y − y on x_{k+1}.
                let jac = &evals[s].jac_f;
                let lam = self.pos_lam[s + 1];
                let xn = self.pos_x[s + 1];
                for j in 0..nx {
                    let row = &jac[j * nz..(j + 1) * nz];
                    out[lam + j] = super::dense::dot(row, vz) - v[xn + j];
                    let y = v[lam + j];
                    if y != 0.0 {
                        super::dense::axpy(y, row, hz);
                    }
                    out[xn + j] -= y;
                }
            }
            for &(a, pa) in zmap {
                out[pa] += hz[a];
            }
        }
    }
}

/// Mirrors the upper triangle of the row-major `nz × nz` matrix `h` into its lower one
/// (the assembly and the factorisations read the upper triangle of a stage Hessian).
pub fn symmetrize(h: &mut [f64], nz: usize) {
    for a in 0..nz {
        for b in a + 1..nz {
            h[b * nz + a] = h[a * nz + b];
        }
    }
}

/// Receives the entries of the KKT matrix, `row ≥ col`.
pub trait Sink {
    /// One entry; entries at the same position add up.
    fn push(&mut self, row: usize, col: usize, value: f64);
}

/// Records the positions pushed.
#[derive(Debug, Default)]
struct PatternSink {
    entries: Vec<(usize, usize)>,
}

impl Sink for PatternSink {
    fn push(&mut self, row: usize, col: usize, _value: f64) {
        self.entries.push((col, row));
    }
}

/// The fixed lower-triangle CSC pattern of `K` and the slot of every push.
#[derive(Debug, Clone)]
pub struct KktPattern {
    /// Matrix dimension.
    pub n: usize,
    /// CSC column pointers.
    pub col_ptr: Vec<usize>,
    /// CSC row indices (sorted within each column, the diagonal first).
    pub row_idx: Vec<usize>,
    /// For the i-th push of [`KktLayout::assemble`], its index in the value array.
    pub slots: Vec<usize>,
}

impl KktPattern {
    /// Runs the assembly once symbolically to find the pattern.
    #[must_use]
    pub fn new(layout: &KktLayout, hc: &[Vec<f64>], evals: &[StageEval], diag: &[f64]) -> Self {
        let mut sink = PatternSink::default();
        layout.assemble(hc, evals, diag, &mut sink);
        let n = layout.n;
        let mut sorted = sink.entries.clone();
        sorted.sort_unstable();
        sorted.dedup();
        let mut col_ptr = vec![0usize; n + 1];
        let mut row_idx = Vec::with_capacity(sorted.len());
        for &(c, r) in &sorted {
            col_ptr[c + 1] += 1;
            row_idx.push(r);
        }
        for c in 0..n {
            col_ptr[c + 1] += col_ptr[c];
        }
        let slots = sink
            .entries
            .iter()
            .map(|&(c, r)| {
                let col = &row_idx[col_ptr[c]..col_ptr[c + 1]];
                // Every pushed entry is in `sorted`, so the search succeeds.
                col_ptr[c] + col.binary_search(&r).unwrap_or(0)
            })
            .collect();
        Self {
            n,
            col_ptr,
            row_idx,
            slots,
        }
    }

    /// Number of stored (lower-triangle) entries.
    #[must_use]
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Writes the values of `K` into `values` (length [`Self::nnz`]).
    pub fn fill(
        &self,
        layout: &KktLayout,
        hc: &[Vec<f64>],
        evals: &[StageEval],
        diag: &[f64],
        values: &mut [f64],
    ) {
        values.fill(0.0);
        let mut sink = ValueSink {
            slots: &self.slots,
            values,
            next: 0,
        };
        layout.assemble(hc, evals, diag, &mut sink);
    }

    /// `out = K v` for the symmetric matrix whose lower triangle is `values`.
    pub fn sym_matvec(&self, values: &[f64], v: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for c in 0..self.n {
            let (start, end) = (self.col_ptr[c], self.col_ptr[c + 1]);
            let vc = v[c];
            let mut acc = 0.0;
            // Rows are sorted with the diagonal first.
            for (&r, &a) in self.row_idx[start..end].iter().zip(&values[start..end]) {
                out[r] += a * vc;
                acc += a * v[r];
            }
            // The diagonal entry was counted in both; remove it once.
            if start < end && self.row_idx[start] == c {
                acc -= values[start] * vc;
            }
            out[c] += acc;
        }
    }
}

struct ValueSink<'a> {
    slots: &'a [usize],
    values: &'a mut [f64],
    next: usize,
}

impl Sink for ValueSink<'_> {
    fn push(&mut self, _row: usize, _col: usize, value: f64) {
        self.values[self.slots[self.next]] += value;
        self.next += 1;
    }
}
