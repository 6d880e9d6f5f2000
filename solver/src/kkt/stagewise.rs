//! A stage-structured LDLᵀ of the interleaved KKT matrix: the band of the banded backend
//! cut into one dense *panel* per stage (a forward Riccati recursion written as an LDLᵀ).
//!
//! Group `k` holds the pivots `[λ_k, x_k, u_k]` (group 0: `[u_0]`, group N: `[λ_N, x_N]`),
//! contiguous in the KKT order. Its panel has one column per pivot and the rows
//!
//! ```text
//! [ own pivots (m) | λ_{k+1} (nx, absent for k = N) | p (np) ]
//! ```
//!
//! which are all the rows a pivot of the group can reach: the next stage only through
//! its dynamics multipliers, and the global variables. The first `m + nx` rows are
//! contiguous in the KKT order. Columns are stored in quads, each quad row-major with
//! the four columns interleaved (`[f64; 4]` per row, "panel-major"): an update of four
//! target columns by four pivots is one pass over rows of 4-wide vectors.
//!
//! Right-looking elimination in the KKT order, one quad of pivots at a time: its 4 × 4
//! diagonal triangle, its rows below (one recurrence per row), then each later quad of
//! the panel and of the *carry* (the Schur complement on `(λ_{k+1}, p)`, added to the
//! next panel and to the dense `p` block, which is factorised last). Structural zeros
//! are skipped: a λ pivot `λ_q` reaches only the λ rows, the x rows `x_0..=x_q` (its
//! column is `−I` on `x_k` before elimination) and the p rows, and quads whose weights
//! are exactly zero are not updated.
//!
//! Pivots, their order and their regularisation are those of the banded and faer
//! backends (`±δ` for wrong-sign or tiny pivots with sign hints, only exact zeros
//! without), so `D` gives the same inertia.

use super::assembly::{KktParts, KktPattern};
use super::traits::{FactorError, FactorInfo, KktFactor, regularise_pivot};
use crate::problem::OcpDims;

/// Four columns of one row.
type Chunk = [f64; 4];

/// Keeps LLVM's loop vectoriser off a loop over rows of chunks. Each row is already one
/// 4-wide operation, which the SLP vectoriser turns into two SSE2 (or one AVX)
/// instructions per step; left alone, the loop vectoriser instead interleaves two rows
/// with lane shuffles and a long prologue, about twice the instructions at our row counts
/// (callgrind). The empty `black_box` emits no instruction.
#[inline(always)]
fn row_barrier() {
    std::hint::black_box(());
}

/// One group of pivots and its panel.
#[derive(Debug, Clone, Copy)]
struct Group {
    /// KKT position of the first pivot.
    start: usize,
    /// Number of pivots.
    m: usize,
    /// Leading λ pivots (`nx`, or 0 for group 0).
    lam: usize,
    /// Rows of the next stage's multipliers (`nx`, or 0 for the last group).
    next: usize,
    /// Panel rows `m + next + np`.
    rows: usize,
    /// Quads of columns, `⌈m / 4⌉`.
    quads: usize,
    /// Chunk offset of the panel in the store (quad `b` at `off + b · rows`).
    off: usize,
}

impl Group {
    /// The rows below quad `b` that its columns reach: `(first, own_end)`; for a λ-only
    /// quad the own rows end at `x_{j1−1}` and the p rows follow separately, otherwise
    /// the range runs to the end of the panel.
    #[inline(always)]
    fn reach(&self, b: usize) -> (usize, usize, usize, bool) {
        let j0 = 4 * b;
        let j1 = (j0 + 4).min(self.m);
        let lam_only = j1 <= self.lam;
        let own_end = if lam_only { self.lam + j1 } else { self.rows };
        (j0, j1, own_end, lam_only)
    }
}

/// Stage-structured LDLᵀ (see the module documentation).
#[derive(Debug, Clone)]
pub struct StagewiseLdlt {
    dims: OcpDims,
    n: usize,
    pos_p: usize,
    groups: Vec<Group>,
    /// Panels.
    store: Vec<Chunk>,
    /// The dense `np × np` block of the global variables, column-major.
    pp: Vec<f64>,
    /// Schur complement on `(λ_{k+1}, p)` of one group, in quads like a panel: carry row
    /// and column `c` are panel row `m + c`.
    carry: Vec<Chunk>,
    d: Vec<f64>,
    inv_d: Vec<f64>,
    signs: Vec<i8>,
    delta: f64,
    eps: f64,
    /// For each stored entry of the CSC pattern, its element index in `store`
    /// (`usize::MAX - i` for entry `i` of `pp`).
    csc_target: Vec<usize>,
    /// Run the AVX2 + FMA kernels ([`super::isa`]).
    v3: bool,
}

/// Column `j` (a non-λ pivot, lane `lane` of `quad`) of group `g`, without the diagonal
/// term: Hessian rows, Jacobian rows, p rows.
#[allow(clippy::too_many_arguments)]
fn load_column(
    quad: &mut [Chunk],
    lane: usize,
    j: usize,
    g: &Group,
    z0: usize,
    h: &[f64],
    jac: Option<&[f64]>,
    nz: usize,
    p0: usize,
) {
    let za = z0 + (j - g.lam);
    let row_c = g.m + g.next;
    let hrow = &h[za * nz..(za + 1) * nz];
    for (row, &v) in quad[j..g.m].iter_mut().zip(&hrow[za..]) {
        row[lane] = v;
    }
    if let Some(jac) = jac {
        for (jr, row) in quad[g.m..row_c].iter_mut().enumerate() {
            row[lane] = jac[jr * nz + za];
        }
    }
    for (row, &v) in quad[row_c..].iter_mut().zip(&hrow[p0..]) {
        row[lane] = v;
    }
}

/// Element `(row, col)` of a panel at chunk offset `off` with `rows` rows.
#[inline(always)]
fn at(off: usize, rows: usize, row: usize, col: usize) -> (usize, usize) {
    (off + (col / 4) * rows + row, col % 4)
}

/// The rows below a quad of `B ≤ 4` pivots: `a_q ← (a_q − Σ_{p<q} w[p][q] a_p) / d_q`
/// lane by lane in pivot order, with the in-block multipliers `w[p][q] = d_p l_p[q]`.
#[inline(always)]
fn quad_rows<const B: usize>(rows: &mut [Chunk], w: &[[f64; 4]; 4], inv: &[f64; 4]) {
    for a in rows {
        row_barrier();
        let v0 = a[0] * inv[0];
        a[0] = v0;
        if B > 1 {
            let v1 = (a[1] - w[0][1] * v0) * inv[1];
            a[1] = v1;
            if B > 2 {
                let v2 = (a[2] - (w[0][2] * v0 + w[1][2] * v1)) * inv[2];
                a[2] = v2;
                if B > 3 {
                    a[3] = (a[3] - (w[0][3] * v0 + w[1][3] * v1 + w[2][3] * v2)) * inv[3];
                }
            }
        }
    }
}

/// A quad of four target columns loses `Σ_q l_q ⊗ wt[q]` on its rows `dst`, with the
/// source quad's rows `src` (`wt[q][r] = d_q l_q[t_r]`, the weight of pivot `q` for target
/// `r`). Called through non-inlined wrappers ([`quad_update`], [`quad_update_v3`]): the
/// two slice arguments do not alias, so the loop needs no checks.
#[inline(always)]
fn quad_update_body<const B: usize>(dst: &mut [Chunk], src: &[Chunk], wt: &[Chunk; 4]) {
    let src = &src[..dst.len()];
    for (t, l) in dst.iter_mut().zip(src) {
        row_barrier();
        let mut acc = [0.0; 4];
        for r in 0..4 {
            acc[r] = l[0] * wt[0][r];
        }
        for q in 1..B {
            for r in 0..4 {
                acc[r] += l[q] * wt[q][r];
            }
        }
        for r in 0..4 {
            t[r] -= acc[r];
        }
    }
}

/// [`quad_update_body`] for the baseline instruction set.
#[inline(never)]
fn quad_update<const B: usize>(dst: &mut [Chunk], src: &[Chunk], wt: &[Chunk; 4]) {
    quad_update_body::<B>(dst, src, wt);
}

/// [`quad_update_body`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
fn quad_update_v3<const B: usize>(dst: &mut [Chunk], src: &[Chunk], wt: &[Chunk; 4]) {
    quad_update_body::<B>(dst, src, wt);
}

/// [`quad_update`], or [`quad_update_v3`] when `V3`.
#[inline(always)]
#[allow(unsafe_code)]
fn update<const B: usize, const V3: bool>(dst: &mut [Chunk], src: &[Chunk], wt: &[Chunk; 4]) {
    #[cfg(target_arch = "x86_64")]
    if V3 {
        // SAFETY: `V3` is true only in kernels entered after `isa::avx2_fma()` detected
        // AVX2 and FMA on this CPU.
        unsafe { quad_update_v3::<B>(dst, src, wt) };
        return;
    }
    quad_update::<B>(dst, src, wt);
}

/// `wt[q][r] = d_q l_q[row r]` for the (up to) four rows `src`; `None` when all are zero.
#[inline(always)]
fn weights<const B: usize>(src: &[Chunk], d: &[f64; 4]) -> Option<[Chunk; 4]> {
    let mut wt = [[0.0; 4]; 4];
    let mut any = false;
    for (r, row) in src.iter().take(4).enumerate() {
        for q in 0..B {
            wt[q][r] = d[q] * row[q];
            any |= wt[q][r] != 0.0;
        }
    }
    any.then_some(wt)
}

/// Calls `$f::<B>` for the block width `B = $b ∈ 1..=4`.
macro_rules! by_width {
    ($b:expr, $f:ident ($($arg:expr),* $(,)?)) => {
        match $b {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            _ => $f::<4>($($arg),*),
        }
    };
}

/// The pivot rule of a quad: sign hints, regularisation, and where pivots go.
#[derive(Debug)]
struct Pivots<'a> {
    /// Expected signs of the quad's pivots.
    signs: &'a [i8],
    hints: bool,
    delta: f64,
    eps: f64,
    /// The quad's entries of `D` and `D⁻¹`.
    d: &'a mut [f64],
    inv_d: &'a mut [f64],
}

/// Where a quad's columns act, in panel rows.
#[derive(Debug, Clone, Copy)]
struct QuadJob {
    /// The quad's first pivot (a multiple of four).
    j0: usize,
    /// First row below the quad (`j0 + B`).
    below: usize,
    /// End of the first range of rows below (own and λ_{k+1} rows, and p unless λ-only).
    own_end: usize,
    /// The p rows of a λ-only quad (else empty).
    p_rows: (usize, usize),
    /// Later quads of the panel it updates.
    t_quads: usize,
    /// First carry quad it updates, and the carry's quads.
    carry_q: (usize, usize),
    /// Panel row of carry row 0 (`m`), the carry's rows, and their stride (padded).
    carry_row: usize,
    carry_rows: usize,
    carry_stride: usize,
}

/// One quad of `B ≤ 4` pivots: its diagonal triangle (fixed size), then its rows below,
/// then every later quad of the panel and of the carry it reaches. `quad` holds its rows,
/// `rest` the panel's later quads. Returns the local index of a non-finite pivot. `V3`:
/// inlined into the AVX2 + FMA kernel ([`process_quad`] picks).
#[inline(always)]
fn process_quad_body<const B: usize, const V3: bool>(
    quad: &mut [Chunk],
    rest: &mut [Chunk],
    carry: &mut [Chunk],
    piv: Pivots<'_>,
    info: &mut FactorInfo,
    job: &QuadJob,
) -> Result<(), usize> {
    let j0 = job.j0;
    let rows = quad.len();
    // The diagonal triangle on a local copy: a[t][r] = column j0 + t, row j0 + r.
    let mut a = [[0.0; 4]; 4];
    for r in 0..B {
        for t in 0..=r {
            a[t][r] = quad[j0 + r][t];
        }
    }
    let mut w = [[0.0; 4]; 4];
    let mut inv = [0.0; 4];
    let mut d = [0.0; 4];
    for j in 0..B {
        let dj = regularise_pivot(a[j][j], piv.signs[j], piv.hints, piv.delta, piv.eps, info);
        if !dj.is_finite() {
            return Err(j);
        }
        d[j] = dj;
        inv[j] = 1.0 / dj;
        for r in j + 1..B {
            w[j][r] = a[j][r];
            a[j][r] *= inv[j];
        }
        for t in j + 1..B {
            for r in t..B {
                a[t][r] -= a[j][r] * w[j][t];
            }
        }
    }
    for r in 0..B {
        for t in 0..=r {
            quad[j0 + r][t] = a[t][r];
        }
    }
    piv.d[..B].copy_from_slice(&d[..B]);
    piv.inv_d[..B].copy_from_slice(&inv[..B]);
    // The rows below.
    let p_rows = job.p_rows.0..job.p_rows.1;
    quad_rows::<B>(&mut quad[job.below..job.own_end], &w, &inv);
    quad_rows::<B>(&mut quad[p_rows.clone()], &w, &inv);
    let quad = &*quad;
    // Later quads of the panel: target quad `tq` starts at row (and column) `t0`.
    for (tq, dst) in rest.chunks_exact_mut(rows).take(job.t_quads).enumerate() {
        let t0 = j0 + 4 * (tq + 1);
        let Some(wt) = weights::<B>(&quad[t0..], &d) else {
            continue;
        };
        if t0 < job.own_end {
            update::<B, V3>(&mut dst[t0..job.own_end], &quad[t0..job.own_end], &wt);
        }
        update::<B, V3>(&mut dst[p_rows.clone()], &quad[p_rows.clone()], &wt);
    }
    // The carry: quad `cq` of carry columns starts at carry row `c0`.
    let (cr, qr) = (job.carry_row, job.carry_rows);
    if qr == 0 {
        return Ok(());
    }
    for (cq, dst) in carry
        .chunks_exact_mut(job.carry_stride)
        .enumerate()
        .take(job.carry_q.1)
        .skip(job.carry_q.0)
    {
        let c0 = 4 * cq;
        let Some(wt) = weights::<B>(&quad[cr + c0..cr + qr], &d) else {
            continue;
        };
        update::<B, V3>(&mut dst[c0..qr], &quad[cr + c0..cr + qr], &wt);
    }
    Ok(())
}

/// [`process_quad_body`] for the baseline instruction set.
#[inline(never)]
fn process_quad_portable<const B: usize>(
    quad: &mut [Chunk],
    rest: &mut [Chunk],
    carry: &mut [Chunk],
    piv: Pivots<'_>,
    info: &mut FactorInfo,
    job: &QuadJob,
) -> Result<(), usize> {
    process_quad_body::<B, false>(quad, rest, carry, piv, info, job)
}

/// [`process_quad_body`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
fn process_quad_v3<const B: usize>(
    quad: &mut [Chunk],
    rest: &mut [Chunk],
    carry: &mut [Chunk],
    piv: Pivots<'_>,
    info: &mut FactorInfo,
    job: &QuadJob,
) -> Result<(), usize> {
    process_quad_body::<B, true>(quad, rest, carry, piv, info, job)
}

/// One quad of pivots with the kernels of the instruction set `v3` (AVX2 + FMA) or not.
#[inline(always)]
#[allow(unsafe_code)]
fn process_quad<const B: usize>(
    v3: bool,
    quad: &mut [Chunk],
    rest: &mut [Chunk],
    carry: &mut [Chunk],
    piv: Pivots<'_>,
    info: &mut FactorInfo,
    job: &QuadJob,
) -> Result<(), usize> {
    #[cfg(target_arch = "x86_64")]
    if v3 {
        // SAFETY: `v3` is `isa::avx2_fma()`, which detected AVX2 and FMA on this CPU.
        return unsafe { process_quad_v3::<B>(quad, rest, carry, piv, info, job) };
    }
    process_quad_portable::<B>(quad, rest, carry, piv, info, job)
}

impl StagewiseLdlt {
    /// Lays out the panels for a problem with `dims` in the interleaved order of
    /// [`super::KktLayout`], and maps `pattern` (that layout's pattern) onto them.
    ///
    /// # Errors
    /// [`FactorError::Symbolic`] when the pattern has an entry outside the stage structure.
    pub fn new(
        dims: OcpDims,
        pattern: &KktPattern,
        signs: &[i8],
        delta: f64,
        eps: f64,
    ) -> Result<Self, FactorError> {
        let (n_stages, nx, nu, np) = (dims.horizon, dims.nx, dims.nu, dims.np);
        let mut groups = Vec::with_capacity(n_stages + 1);
        let (mut start, mut off) = (0, 0);
        for k in 0..=n_stages {
            let lam = if k > 0 { nx } else { 0 };
            let m = lam + if k > 0 { nx } else { 0 } + if k < n_stages { nu } else { 0 };
            let next = if k < n_stages { nx } else { 0 };
            let rows = m + next + np;
            let quads = m.div_ceil(4);
            groups.push(Group {
                start,
                m,
                lam,
                next,
                rows,
                quads,
                off,
            });
            start += m;
            off += quads * rows;
        }
        let n = start + np;
        if n != pattern.n || n != signs.len() {
            return Err(FactorError::Symbolic(format!(
                "stage layout has {n} unknowns, the pattern {}",
                pattern.n
            )));
        }
        let q = nx + np;
        // Padded rows of the carry quads so that a quad's four rows always exist.
        let carry_rows = 4 * q.div_ceil(4);
        let mut s = Self {
            dims,
            n,
            pos_p: start,
            groups,
            store: vec![[0.0; 4]; off + 4],
            pp: vec![0.0; np * np],
            carry: vec![[0.0; 4]; q.div_ceil(4) * carry_rows],
            d: vec![0.0; n],
            inv_d: vec![0.0; n],
            signs: signs.to_vec(),
            delta,
            eps,
            csc_target: Vec::new(),
            v3: super::isa::avx2_fma(),
        };
        s.map_pattern(pattern)?;
        Ok(s)
    }

    /// Uses the baseline kernels even where AVX2 + FMA are available (to compare the two).
    #[must_use]
    pub fn with_portable_kernels(mut self) -> Self {
        self.v3 = false;
        self
    }

    /// Whether the AVX2 + FMA kernels run ([`super::isa::avx2_fma`]).
    #[must_use]
    pub fn uses_avx2_fma(&self) -> bool {
        self.v3
    }

    /// The element index in `store` (or `usize::MAX - i` for entry `i` of `pp`) of the
    /// lower-triangle entry `(r, c)`, `r ≥ c`, if the factorisation reads it.
    fn place(&self, r: usize, c: usize) -> Option<usize> {
        let np = self.dims.np;
        if r < c || r >= self.n {
            return None;
        }
        if c >= self.pos_p {
            return Some(usize::MAX - ((c - self.pos_p) * np + (r - self.pos_p)));
        }
        let k = self.groups.partition_point(|g| g.start + g.m <= c);
        let g = self.groups[k];
        let j = c - g.start;
        let i = if r < g.start + g.m + g.next {
            r - g.start
        } else if r >= self.pos_p {
            g.m + g.next + (r - self.pos_p)
        } else {
            return None;
        };
        // A λ column is structurally nonzero on λ, x and p rows only.
        let in_structure = j >= g.lam || i < 2 * g.lam || i >= g.m + g.next;
        let (chunk, lane) = at(g.off, g.rows, i, j);
        in_structure.then_some(4 * chunk + lane)
    }

    fn map_pattern(&mut self, pattern: &KktPattern) -> Result<(), FactorError> {
        let mut target = Vec::with_capacity(pattern.nnz());
        for c in 0..pattern.n {
            for &r in &pattern.row_idx[pattern.col_ptr[c]..pattern.col_ptr[c + 1]] {
                let t = self.place(r, c).ok_or_else(|| {
                    FactorError::Symbolic(format!(
                        "KKT entry ({r}, {c}) outside the stage structure"
                    ))
                })?;
                target.push(t);
            }
        }
        self.csc_target = target;
        Ok(())
    }

    /// Writes the matrix given by its pieces into the panels, in the same entries as
    /// [`super::KktLayout::assemble`]; every other place of the panels becomes zero.
    fn load_parts(&mut self, parts: &KktParts<'_>) {
        let (nx, nu, np) = (self.dims.nx, self.dims.nu, self.dims.np);
        let nz = nx + nu + np;
        let n_stages = self.dims.horizon;
        let (diag, hc, evals) = (parts.diag, parts.hc, parts.evals);
        let pp = &mut self.pp;
        pp.fill(0.0);
        for h in hc {
            for a in 0..np {
                let row = &h[(nx + nu + a) * nz + nx + nu..(nx + nu + a + 1) * nz];
                for b in a..np {
                    pp[a * np + b] += row[b];
                }
            }
        }
        for a in 0..np {
            pp[a * np + a] += diag[self.pos_p + a];
        }
        // Only the entries the elimination reads are written: every lower-triangle entry of
        // a non-λ column, and the λ columns' λ, x and p rows (their fill and the `−I`);
        // the λ columns' other rows are zeroed for quads that mix λ and x columns, and the
        // padding columns of the last quad are zeroed.
        for (k, g) in self.groups.iter().enumerate() {
            let rows = g.rows;
            let panel = &mut self.store[g.off..g.off + g.quads * rows];
            let row_c = g.m + g.next;
            if g.lam > 0 {
                let jac = &evals[k - 1].jac_f;
                // Quads of λ columns only: their λ and x rows zeroed as whole rows.
                for b in 0..g.lam / 4 {
                    let quad = &mut panel[b * rows..(b + 1) * rows];
                    quad[4 * b..2 * g.lam].fill([0.0; 4]);
                }
                for j in 0..g.lam {
                    let (quad, lane) = (&mut panel[(j / 4) * rows..(j / 4 + 1) * rows], j % 4);
                    if 4 * (j / 4 + 1) > g.lam {
                        for row in &mut quad[j..row_c] {
                            row[lane] = 0.0;
                        }
                    }
                    quad[j][lane] = diag[g.start + j];
                    quad[g.lam + j][lane] = -1.0;
                    for a in 0..np {
                        quad[row_c + a][lane] = jac[j * nz + nx + nu + a];
                    }
                }
            }
            // z-index of the first non-λ pivot: x_k for k ≥ 1, u_0 for k = 0.
            let z0 = if k == 0 { nx } else { 0 };
            let h = &hc[k];
            let jac = (k < n_stages).then(|| &evals[k].jac_f[..]);
            for b in g.lam / 4..g.quads {
                let j0 = 4 * b;
                let quad = &mut panel[b * rows..(b + 1) * rows];
                if j0 < g.lam {
                    // A quad mixing λ and x columns: entry by entry.
                    for j in g.lam..(j0 + 4).min(g.m) {
                        load_column(quad, j % 4, j, g, z0, h, jac, nz, nx + nu);
                    }
                } else if z0 + (j0 - g.lam) + 4 <= nz {
                    // The Hessian is symmetric (the IPM mirrors it), so row `i` of a quad
                    // of x/u columns is four consecutive entries of one row of `h`, of
                    // the Jacobian or of the p rows of `h`. Entries above the diagonal and
                    // in padding columns are never read.
                    let za0 = z0 + (j0 - g.lam);
                    let copy = |rows: &mut [Chunk], src: &[f64], first: usize| {
                        for (r, row) in rows.iter_mut().enumerate() {
                            let s = &src[(first + r) * nz + za0..(first + r) * nz + za0 + 4];
                            *row = [s[0], s[1], s[2], s[3]];
                        }
                    };
                    let (own, rest) = quad.split_at_mut(g.m);
                    let (lam_next, p_rows) = rest.split_at_mut(g.next);
                    copy(&mut own[j0..], h, z0 + j0 - g.lam);
                    if let Some(jac) = jac {
                        copy(lam_next, jac, 0);
                    }
                    copy(p_rows, h, nx + nu);
                } else {
                    // The last quad of a small problem reaches past the end of a row.
                    for j in j0..(j0 + 4).min(g.m) {
                        load_column(quad, j % 4, j, g, z0, h, jac, nz, nx + nu);
                    }
                }
                for j in j0.max(g.lam)..(j0 + 4).min(g.m) {
                    quad[j][j % 4] += diag[g.start + j];
                }
            }
            // Padding columns of the last quad are zero (the solves read them times zero).
            for j in g.m..4 * g.quads {
                let (quad, lane) = (&mut panel[(j / 4) * rows..(j / 4 + 1) * rows], j % 4);
                for row in quad.iter_mut() {
                    row[lane] = 0.0;
                }
            }
        }
    }

    /// Eliminates every group, then the dense `p` block.
    fn eliminate(&mut self, sign_hints: bool) -> Result<FactorInfo, FactorError> {
        let mut info = FactorInfo::default();
        for k in 0..self.groups.len() {
            self.eliminate_group(k, sign_hints, &mut info)?;
        }
        let np = self.dims.np;
        for a in 0..np {
            let raw = self.pp[a * np + a];
            let index = self.pos_p + a;
            let d = regularise_pivot(
                raw,
                self.signs[index],
                sign_hints,
                self.delta,
                self.eps,
                &mut info,
            );
            if !d.is_finite() {
                return Err(FactorError::ZeroPivot { index });
            }
            self.d[index] = d;
            self.inv_d[index] = 1.0 / d;
            let inv = 1.0 / d;
            let (left, right) = self.pp.split_at_mut((a + 1) * np);
            let col = &mut left[a * np..];
            for v in &mut col[a + 1..np] {
                *v *= inv;
            }
            for b in a + 1..np {
                let w = d * col[b];
                if w != 0.0 {
                    let dst = &mut right[(b - a - 1) * np..(b - a) * np];
                    for (x, l) in dst[b..].iter_mut().zip(&col[b..np]) {
                        *x -= w * l;
                    }
                }
            }
        }
        info.negative_pivots = Some(self.d.iter().filter(|&&v| v < 0.0).count());
        Ok(info)
    }

    fn eliminate_group(
        &mut self,
        k: usize,
        sign_hints: bool,
        info: &mut FactorInfo,
    ) -> Result<(), FactorError> {
        let g = self.groups[k];
        let np = self.dims.np;
        let v3 = self.v3;
        let Self {
            store,
            pp,
            carry,
            d,
            inv_d,
            signs,
            groups,
            delta,
            eps,
            ..
        } = self;
        let rows = g.rows;
        let q = g.next + np;
        let (cq, cr) = (q.div_ceil(4), 4 * q.div_ceil(4));
        let carry = &mut carry[..cq * cr];
        carry.fill([0.0; 4]);
        let panel = &mut store[g.off..g.off + g.quads * rows];
        for b in 0..g.quads {
            let (j0, j1, own_end, lam_only) = g.reach(b);
            let (_, tail) = panel.split_at_mut(b * rows);
            let (quad, rest) = tail.split_at_mut(rows);
            let pivots = g.start + j0..g.start + j1;
            let piv = Pivots {
                signs: &signs[pivots.clone()],
                hints: sign_hints,
                delta: *delta,
                eps: *eps,
                d: &mut d[pivots.clone()],
                inv_d: &mut inv_d[pivots],
            };
            // A λ-only quad reaches the λ columns after it and the x columns
            // x_0..x_{j1−1}; the carry only on p.
            let t_end = if lam_only { g.lam + j1 } else { g.m };
            let job = QuadJob {
                j0,
                below: j1,
                own_end,
                p_rows: if lam_only {
                    (g.m + g.next, rows)
                } else {
                    (rows, rows)
                },
                t_quads: t_end.div_ceil(4).saturating_sub(b + 1),
                carry_q: (if lam_only { g.next / 4 } else { 0 }, cq),
                carry_row: g.m,
                carry_rows: q,
                carry_stride: cr,
            };
            by_width!(
                j1 - j0,
                process_quad(v3, quad, rest, carry, piv, info, &job)
            )
            .map_err(|j| FactorError::ZeroPivot {
                index: g.start + j0 + j,
            })?;
        }
        // Into the next panel's λ columns (λ and p rows) and the p block.
        if let Some(h) = groups.get(k + 1) {
            let h_row_c = h.m + h.next;
            for a in 0..g.next {
                let src = &carry[(a / 4) * cr..(a / 4 + 1) * cr];
                let dst = &mut store[h.off + (a / 4) * h.rows..h.off + (a / 4 + 1) * h.rows];
                let lane = a % 4;
                for b in a..g.next {
                    dst[b][lane] += src[b][lane];
                }
                for i in 0..np {
                    dst[h_row_c + i][lane] += src[g.next + i][lane];
                }
            }
        }
        for a in 0..np {
            let c = g.next + a;
            let src = &carry[(c / 4) * cr..(c / 4 + 1) * cr];
            for b in a..np {
                pp[a * np + b] += src[g.next + b][c % 4];
            }
        }
        Ok(())
    }
}

/// Forward substitution `L z = b` on one group: `own` are the right-hand side's rows of
/// the group and the next stage's multipliers, `p` those of the global variables.
#[inline(always)]
fn forward_group(g: &Group, panel: &[Chunk], own: &mut [f64], p: &mut [f64]) {
    let rows = g.rows;
    for b in 0..g.quads {
        let quad = &panel[b * rows..(b + 1) * rows];
        let (j0, j1, _, _) = g.reach(b);
        by_width!(j1 - j0, forward_quad(g, b, quad, own, p));
    }
}

/// One quad of [`forward_group`], `B` pivots wide (its triangle unrolled).
#[inline(always)]
fn forward_quad<const B: usize>(
    g: &Group,
    b: usize,
    quad: &[Chunk],
    own: &mut [f64],
    p: &mut [f64],
) {
    let rows = g.rows;
    let row_c = g.m + g.next;
    let (j0, j1, own_end, lam_only) = g.reach(b);
    let tri = &quad[j0..j0 + B];
    let x = &mut own[j0..j0 + B];
    let mut v = [0.0; 4];
    for j in 0..B {
        let mut xj = x[j];
        for t in 0..j {
            xj -= tri[j][t] * v[t];
        }
        v[j] = xj;
        x[j] = xj;
    }
    let own_rows = j1..own_end.min(row_c);
    for (y, l) in own[own_rows.clone()].iter_mut().zip(&quad[own_rows]) {
        row_barrier();
        *y -= (l[0] * v[0] + l[1] * v[1]) + (l[2] * v[2] + l[3] * v[3]);
    }
    if lam_only || own_end > row_c {
        for (y, l) in p.iter_mut().zip(&quad[row_c..rows]) {
            row_barrier();
            *y -= (l[0] * v[0] + l[1] * v[1]) + (l[2] * v[2] + l[3] * v[3]);
        }
    }
}

/// Backward substitution `Lᵀ x = z` on one group (rows as in [`forward_group`]).
#[inline(always)]
fn backward_group(g: &Group, panel: &[Chunk], own: &mut [f64], p: &[f64]) {
    let rows = g.rows;
    for b in (0..g.quads).rev() {
        let quad = &panel[b * rows..(b + 1) * rows];
        let (j0, j1, _, _) = g.reach(b);
        by_width!(j1 - j0, backward_quad(g, b, quad, own, p));
    }
}

/// One quad of [`backward_group`], `B` pivots wide (its triangle unrolled).
#[inline(always)]
fn backward_quad<const B: usize>(g: &Group, b: usize, quad: &[Chunk], own: &mut [f64], p: &[f64]) {
    let rows = g.rows;
    let row_c = g.m + g.next;
    let (j0, j1, own_end, lam_only) = g.reach(b);
    let mut acc = [0.0; 4];
    let own_rows = j1..own_end.min(row_c);
    for (y, l) in own[own_rows.clone()].iter().zip(&quad[own_rows]) {
        row_barrier();
        for r in 0..4 {
            acc[r] += l[r] * y;
        }
    }
    if lam_only || own_end > row_c {
        for (y, l) in p.iter().zip(&quad[row_c..rows]) {
            row_barrier();
            for r in 0..4 {
                acc[r] += l[r] * y;
            }
        }
    }
    let tri = &quad[j0..j0 + B];
    let x = &mut own[j0..j0 + B];
    for j in (0..B).rev() {
        let mut xj = x[j] - acc[j];
        for t in j + 1..B {
            xj -= tri[t][j] * x[t];
        }
        x[j] = xj;
    }
}

impl KktFactor for StagewiseLdlt {
    fn factor(&mut self, values: &[f64], sign_hints: bool) -> Result<FactorInfo, FactorError> {
        self.store.fill([0.0; 4]);
        for (&t, &v) in self.csc_target.iter().zip(values) {
            if t >= 4 * self.store.len() {
                self.pp[usize::MAX - t] = v;
            } else {
                self.store[t / 4][t % 4] = v;
            }
        }
        self.eliminate(sign_hints)
    }

    fn factor_parts(
        &mut self,
        parts: &KktParts<'_>,
        _values: &mut [f64],
        sign_hints: bool,
    ) -> Result<FactorInfo, FactorError> {
        self.load_parts(parts);
        self.eliminate(sign_hints)
    }

    #[allow(unsafe_code)]
    fn solve(&mut self, rhs: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.v3 {
            // SAFETY: `v3` is `isa::avx2_fma()`, which detected AVX2 and FMA on this CPU.
            unsafe { solve_v3(self, rhs) };
            return;
        }
        solve_portable(self, rhs);
    }
}

/// [`solve_body`] for the baseline instruction set.
#[inline(never)]
fn solve_portable(f: &StagewiseLdlt, rhs: &mut [f64]) {
    solve_body(f, rhs);
}

/// [`solve_body`] compiled for AVX2 + FMA (the same operations, four lanes wide: the
/// result is the same to the last bit, as no multiply-add is fused).
#[cfg(target_arch = "x86_64")]
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
fn solve_v3(f: &StagewiseLdlt, rhs: &mut [f64]) {
    solve_body(f, rhs);
}

/// `L D Lᵀ x = b` in place: forward over the groups, the dense `p` block, the diagonal,
/// backward.
#[inline(always)]
fn solve_body(f: &StagewiseLdlt, rhs: &mut [f64]) {
    let np = f.dims.np;
    let pos_p = f.pos_p;
    let (store, pp) = (&f.store, &f.pp);
    let (head, p) = rhs.split_at_mut(pos_p);
    // Forward: L z = b.
    for g in &f.groups {
        let panel = &store[g.off..g.off + g.quads * g.rows];
        forward_group(g, panel, &mut head[g.start..g.start + g.m + g.next], p);
    }
    for a in 0..np {
        let v = p[a];
        for b in a + 1..np {
            p[b] -= pp[a * np + b] * v;
        }
    }
    // Diagonal.
    for (x, inv) in rhs.iter_mut().zip(&f.inv_d) {
        *x *= inv;
    }
    // Backward: Lᵀ x = z.
    let (head, p) = rhs.split_at_mut(pos_p);
    for a in (0..np).rev() {
        let mut acc = 0.0;
        for b in a + 1..np {
            acc += pp[a * np + b] * p[b];
        }
        p[a] -= acc;
    }
    for g in f.groups.iter().rev() {
        let panel = &store[g.off..g.off + g.quads * g.rows];
        backward_group(g, panel, &mut head[g.start..g.start + g.m + g.next], p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::functions::Stage;
    use crate::functions::StageEval;
    use crate::kkt::{BandedLdlt, KktLayout};
    use test_support::Lcg64;

    /// Random stage blocks: symmetric Hessians (diagonally dominant, or indefinite), dense
    /// Jacobians, and the interior-point diagonal.
    fn random_parts(
        dims: OcpDims,
        seed: u64,
        definite: bool,
        dual_diag: f64,
    ) -> (KktLayout, Vec<Vec<f64>>, Vec<StageEval>, Vec<f64>) {
        let mut rng = Lcg64(seed);
        let layout = KktLayout::new(dims);
        let nz = dims.nz();
        let n = dims.horizon;
        let mut evals: Vec<StageEval> = (0..n)
            .map(|k| StageEval::for_stage(&dims, Stage::Path(k)))
            .collect();
        evals.push(StageEval::for_stage(&dims, Stage::Terminal));
        evals.push(StageEval::for_stage(&dims, Stage::Global));
        let mut hc = Vec::new();
        for e in &mut evals {
            // Contractive dynamics keep the matrix well conditioned over the horizon.
            for v in &mut e.jac_f {
                *v = rng.range(-1.0, 1.0) * 0.6 / (dims.nx + dims.nu) as f64;
            }
            let mut h = vec![0.0; nz * nz];
            for a in 0..nz {
                for b in a..nz {
                    let v = rng.range(-1.0, 1.0) * 0.3;
                    h[a * nz + b] = v;
                    h[b * nz + a] = v;
                }
                h[a * nz + a] += if definite {
                    3.0
                } else {
                    rng.range(-1.0, 1.0) * 2.0
                };
            }
            hc.push(h);
        }
        let diag = layout
            .signs
            .iter()
            .map(|&s| {
                if s > 0 {
                    0.5 + rng.range(-1.0, 1.0).abs()
                } else {
                    dual_diag * (1.0 + rng.range(-1.0, 1.0).abs())
                }
            })
            .collect();
        (layout, hc, evals, diag)
    }

    #[test]
    fn agrees_with_the_banded_factorisation() {
        let shapes = [
            (20, 8, 3, 3),
            (5, 3, 2, 0),
            (1, 2, 1, 2),
            (7, 4, 1, 1),
            (3, 5, 6, 4),
            (4, 3, 0, 2),
        ];
        for (seed, &(horizon, nx, nu, np)) in shapes.iter().enumerate() {
            let dims = OcpDims {
                horizon,
                nx,
                nu,
                np,
                ..Default::default()
            };
            for definite in [true, false] {
                let (layout, hc, evals, diag) =
                    random_parts(dims, seed as u64 + 1, definite, -0.05);
                let pattern = KktPattern::new(&layout, &hc, &evals, &diag);
                let mut values = vec![0.0; pattern.nnz()];
                pattern.fill(&layout, &hc, &evals, &diag, &mut values);
                let parts = KktParts {
                    layout: &layout,
                    pattern: &pattern,
                    hc: &hc,
                    evals: &evals,
                    diag: &diag,
                };
                let mut banded = BandedLdlt::new(&pattern, &layout.signs, np, 1e-7, 1e-13);
                let mut staged =
                    StagewiseLdlt::new(dims, &pattern, &layout.signs, 1e-7, 1e-13).unwrap();
                let hints = definite;
                let ib = banded.factor(&values, hints).unwrap();
                let is = staged.factor_parts(&parts, &mut [], hints).unwrap();
                assert_eq!(ib, is, "{dims:?} definite={definite}");
                let mut rng = Lcg64(99);
                let rhs: Vec<f64> = (0..layout.n).map(|_| rng.range(-1.0, 1.0)).collect();
                let (mut xb, mut xs) = (rhs.clone(), rhs.clone());
                banded.solve(&mut xb);
                staged.solve(&mut xs);
                let scale = xb.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
                for i in 0..layout.n {
                    assert!(
                        (xb[i] - xs[i]).abs() <= 1e-9 * scale,
                        "{dims:?} definite={definite}: x[{i}] {} vs {}",
                        xb[i],
                        xs[i]
                    );
                }
                // The assembled-values path gives the same factorisation.
                let ic = staged.factor(&values, hints).unwrap();
                assert_eq!(ic, is);
                let mut xc = rhs.clone();
                staged.solve(&mut xc);
                for i in 0..layout.n {
                    assert!((xc[i] - xs[i]).abs() <= 1e-12 * scale);
                }
                // The baseline kernels agree with the AVX2 + FMA ones (when this CPU has
                // them; FMA rounds once per multiply-add, so not bit for bit).
                let mut portable = StagewiseLdlt::new(dims, &pattern, &layout.signs, 1e-7, 1e-13)
                    .unwrap()
                    .with_portable_kernels();
                assert!(!portable.uses_avx2_fma());
                let ip = portable.factor_parts(&parts, &mut [], hints).unwrap();
                assert_eq!(ip.negative_pivots, is.negative_pivots);
                assert_eq!(ip.dynamic_reg_count, is.dynamic_reg_count);
                let mut xp = rhs.clone();
                portable.solve(&mut xp);
                for i in 0..layout.n {
                    assert!(
                        (xp[i] - xs[i]).abs() <= 1e-11 * scale,
                        "{dims:?}: portable x[{i}] {} vs {}",
                        xp[i],
                        xs[i]
                    );
                }
                // And the solution solves K x = b (checked with the block product).
                let mut kx = vec![0.0; layout.n];
                let mut scratch = vec![0.0; 2 * dims.nz()];
                layout.mul_blocks(|s| &hc[s], &evals, &xs, &mut kx, &mut scratch);
                let mut kx_csc = vec![0.0; layout.n];
                pattern.sym_matvec(&values, &xs, &mut kx_csc);
                for i in 0..layout.n {
                    let kxi = kx[i] + diag[i] * xs[i];
                    assert!((kxi - kx_csc[i]).abs() <= 1e-10 * scale);
                    if hints || ib.dynamic_reg_count == 0 {
                        assert!((kxi - rhs[i]).abs() <= 1e-8 * scale, "residual at {i}");
                    }
                }
            }
        }
    }

    /// With the interior point's tiny dual regularisation (δ = 1e-9) the first dual pivots
    /// are about −δ when nu < nx, so pivots of 1/δ appear in this elimination order: both
    /// backends then solve to the same rounding level, not to 1e-12.
    #[test]
    fn as_accurate_as_the_banded_factorisation_with_tiny_dual_regularisation() {
        let dims = OcpDims {
            horizon: 20,
            nx: 8,
            nu: 3,
            np: 3,
            ..Default::default()
        };
        let (layout, hc, evals, diag) = random_parts(dims, 5, true, -1e-9);
        let pattern = KktPattern::new(&layout, &hc, &evals, &diag);
        let mut values = vec![0.0; pattern.nnz()];
        pattern.fill(&layout, &hc, &evals, &diag, &mut values);
        let parts = KktParts {
            layout: &layout,
            pattern: &pattern,
            hc: &hc,
            evals: &evals,
            diag: &diag,
        };
        let mut banded = BandedLdlt::new(&pattern, &layout.signs, dims.np, 1e-7, 1e-13);
        let mut staged = StagewiseLdlt::new(dims, &pattern, &layout.signs, 1e-7, 1e-13).unwrap();
        assert_eq!(
            banded.factor(&values, true).unwrap(),
            staged.factor_parts(&parts, &mut [], true).unwrap()
        );
        let mut rng = Lcg64(3);
        let rhs: Vec<f64> = (0..layout.n).map(|_| rng.range(-1.0, 1.0)).collect();
        let residual = |f: &mut dyn KktFactor| {
            let mut x = rhs.clone();
            f.solve(&mut x);
            let mut kx = vec![0.0; layout.n];
            pattern.sym_matvec(&values, &x, &mut kx);
            (0..layout.n).fold(0.0_f64, |m, i| m.max((kx[i] - rhs[i]).abs()))
        };
        let (rb, rs) = (residual(&mut banded), residual(&mut staged));
        // Backward error of an elimination with pivot growth 1/δ: about ε/δ (|b| ≤ 1).
        let bound = 10.0 * f64::EPSILON / 1e-9;
        assert!(
            rb < bound && rs < bound,
            "stagewise {rs:.2e}, banded {rb:.2e}"
        );
        assert!(rs <= 10.0 * rb, "stagewise {rs:.2e}, banded {rb:.2e}");
    }
}
