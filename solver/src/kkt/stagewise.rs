//! A stage-structured LDLᵀ of the interleaved KKT matrix: the band of the banded backend
//! cut into one dense *panel* per stage, so that every kernel runs on contiguous,
//! 4-aligned columns of fixed structure (a forward Riccati recursion written as an LDLᵀ).
//!
//! Group `k` holds the pivots `[λ_k, x_k, u_k]` (group 0: `[u_0]`, group N: `[λ_N, x_N]`),
//! contiguous in the KKT order. Its panel is column-major with one column per pivot and
//! three row segments, each padded to a multiple of four rows:
//!
//! ```text
//! [ own pivots (m) | λ_{k+1} (nx, absent for k = N) | p (np) ]
//! ```
//!
//! which are all the rows a pivot of the group can reach: the next stage only through
//! its dynamics multipliers, and the global variables.
//!
//! Right-looking elimination in the KKT order, four pivots (one chunk of rows) at a
//! time: the block's own columns by rank-1 updates, the rest of the panel by one rank-4
//! update per column, and the Schur complement on `(λ_{k+1}, p)` by a rank-`m` update
//! into a small carry block that is added to the next panel and to the dense `p` block,
//! factorised last. Kernels work on whole chunks of four rows; the rows above a
//! column's diagonal inside its first chunk take meaningless values and are never read.
//! Structural zeros are skipped: a λ pivot `λ_q` reaches only the λ rows, the x rows
//! `x_0..=x_q` (its column is `−I` on `x_k` before elimination) and the p rows, and
//! columns whose multipliers are exactly zero are not updated.
//!
//! Pivots, their order and their regularisation are those of the banded and faer
//! backends (`±δ` for wrong-sign or tiny pivots with sign hints, only exact zeros
//! without), so `D` gives the same inertia.

use super::assembly::{KktParts, KktPattern};
use super::dense::{Chunk, dots, sub_rank};
use super::factor::{FactorError, FactorInfo, KktFactor, regularise_pivot};
use crate::problem::OcpDims;

/// One group of pivots and its panel (sizes of row segments in chunks of four rows).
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
    /// Chunks of the own, λ_{k+1} and p segments.
    a4: usize,
    b4: usize,
    c4: usize,
    /// Chunks per column.
    r4: usize,
    /// Stored columns: `m` rounded up to a multiple of four (the extra ones stay zero).
    mc: usize,
    /// Chunk offset of the panel in the store.
    off: usize,
    /// Range of this group's blocks in `blocks`.
    blocks: (usize, usize),
}

/// Up to four consecutive pivots, aligned to a chunk, eliminated together.
#[derive(Debug, Clone, Copy)]
struct Block {
    /// Local pivot range `j0..j1` (`j0` a multiple of four).
    j0: usize,
    j1: usize,
    /// The block's columns are nonzero below the block in chunks `j1/4..e1` and, for
    /// λ-only blocks, in the p segment; other blocks reach the whole column (`e1 = r4`).
    e1: usize,
    lam_only: bool,
}

/// Stage-structured LDLᵀ (see the module documentation).
#[derive(Debug, Clone)]
pub struct StagewiseLdlt {
    dims: OcpDims,
    n: usize,
    pos_p: usize,
    groups: Vec<Group>,
    blocks: Vec<Block>,
    /// Panels, chunk-major.
    store: Vec<Chunk>,
    /// The dense `np × np` block of the global variables, column-major.
    pp: Vec<f64>,
    /// Schur complement on `(λ_{k+1}, p)` of one group, square over the panel's padded
    /// λ_{k+1} and p segments (carry row and column `c` = panel row `4 a4 + c`).
    carry: Vec<Chunk>,
    /// One panel column of the right-hand side in the triangular solves.
    y: Vec<Chunk>,
    d: Vec<f64>,
    inv_d: Vec<f64>,
    signs: Vec<i8>,
    delta: f64,
    eps: f64,
    /// For each stored entry of the CSC pattern, its element index in `store`
    /// (`usize::MAX - i` for entry `i` of `pp`).
    csc_target: Vec<usize>,
}

/// Calls `$body` with `$ls` bound to `[&[Chunk]; B]`, the block's columns of `$panel`
/// (`$r4` chunks each, from column `$j0`), for the block width `B = $b ∈ 1..=4`.
macro_rules! with_block {
    ($b:expr, $panel:expr, $j0:expr, $r4:expr, |$ls:ident| $body:expr) => {{
        let col = |q: usize| &$panel[($j0 + q) * $r4..($j0 + q + 1) * $r4];
        match $b {
            1 => {
                let $ls = [col(0)];
                $body
            }
            2 => {
                let $ls = [col(0), col(1)];
                $body
            }
            3 => {
                let $ls = [col(0), col(1), col(2)];
                $body
            }
            _ => {
                let $ls = [col(0), col(1), col(2), col(3)];
                $body
            }
        }
    }};
}

const fn chunks(rows: usize) -> usize {
    rows.div_ceil(4)
}

/// Where a block's columns act, in panel rows and quads of columns.
#[derive(Debug, Clone, Copy)]
struct BlockJob {
    /// Panel rows per column.
    rp: usize,
    /// First row below the block.
    below: usize,
    /// End of the own/λ_{k+1} rows the block reaches.
    row_end: usize,
    /// Start of the p rows when the first range stops short of them (else `rp`).
    p_start: usize,
    /// Quads of panel columns after the block that it updates.
    t_quads: usize,
    /// First and end carry quad it updates.
    carry_q: (usize, usize),
    /// First panel row of the carry (`4 a4`).
    carry_row: usize,
}

/// The pivot rule of a block: sign hints, regularisation, and where pivots go.
#[derive(Debug)]
struct Pivots<'a> {
    /// Expected signs of the block's pivots.
    signs: &'a [i8],
    hints: bool,
    delta: f64,
    eps: f64,
    /// The block's entries of `D` and `D⁻¹`.
    d: &'a mut [f64],
    inv_d: &'a mut [f64],
}

/// One block of `B ≤ 4` pivots whose first row is `j0` (a multiple of four): its diagonal
/// triangle (fixed size, scalar), then everything the block does, in one pass per target:
/// the block's own rows below it, `a_q ← (a_q − Σ_{p<q} w[p][q] a_p) / d_q` with the
/// in-block multipliers `w[p][q] = d_p l_p[q]`; then each quad of later panel columns and
/// of the carry loses `Σ_q d_q l_q[t] l_q`, with the block's multipliers loaded once for
/// four target columns. Quads whose weights are all zero are skipped. `quad` holds the
/// block's four (padded) columns, `rest` the panel's columns after them. Returns the local
/// index of a non-finite pivot.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn process_block<const B: usize>(
    j0: usize,
    quad: &mut [f64],
    rest: &mut [f64],
    carry: &mut [f64],
    piv: Pivots<'_>,
    info: &mut FactorInfo,
    job: &BlockJob,
) -> Result<(), usize> {
    let rp = job.rp;
    // The diagonal triangle on a local copy: a[t][r] = column t, row j0 + r.
    let mut a = [[0.0; 4]; 4];
    for t in 0..B {
        a[t].copy_from_slice(&quad[t * rp + j0..t * rp + j0 + 4]);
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
    for t in 0..B {
        quad[t * rp + j0..t * rp + j0 + B].copy_from_slice(&a[t][..B]);
    }
    piv.d[..B].copy_from_slice(&d[..B]);
    piv.inv_d[..B].copy_from_slice(&inv[..B]);
    let (w, inv, d) = (&w, &inv, &d);
    let ranges = [job.below..job.row_end, job.p_start..rp];
    {
        let (c0, r) = quad.split_at_mut(rp);
        let (c1, r) = r.split_at_mut(rp);
        let (c2, c3) = r.split_at_mut(rp);
        for rows in ranges.clone() {
            let n = rows.len();
            let (a0, a1, a2, a3) = (
                &mut c0[rows.clone()],
                &mut c1[rows.start..rows.start + if B > 1 { n } else { 0 }],
                &mut c2[rows.start..rows.start + if B > 2 { n } else { 0 }],
                &mut c3[rows.start..rows.start + if B > 3 { n } else { 0 }],
            );
            for i in 0..n {
                let v0 = a0[i] * inv[0];
                a0[i] = v0;
                if B > 1 {
                    let v1 = (a1[i] - w[0][1] * v0) * inv[1];
                    a1[i] = v1;
                    if B > 2 {
                        let v2 = (a2[i] - (w[0][2] * v0 + w[1][2] * v1)) * inv[2];
                        a2[i] = v2;
                        if B > 3 {
                            a3[i] = (a3[i] - (w[0][3] * v0 + w[1][3] * v1 + w[2][3] * v2)) * inv[3];
                        }
                    }
                }
            }
        }
    }
    let l: [&[f64]; B] = std::array::from_fn(|q| &quad[q * rp..(q + 1) * rp]);
    for (tq, dst) in rest.chunks_exact_mut(4 * rp).take(job.t_quads).enumerate() {
        let t0 = job.below + 4 * tq;
        let Some(wt) = weights(&l, d, t0) else {
            continue;
        };
        for rows in [t0..job.row_end, ranges[1].clone()] {
            if !rows.is_empty() {
                quad_update(&l, dst, rp, rows, 0, &wt);
            }
        }
    }
    let qp = rp - job.carry_row;
    for cq in job.carry_q.0..job.carry_q.1 {
        let c0 = 4 * cq;
        if let Some(wt) = weights(&l, d, job.carry_row + c0) {
            let dst = &mut carry[c0 * qp..(c0 + 4) * qp];
            quad_update(&l, dst, qp, c0..qp, job.carry_row, &wt);
        }
    }
    Ok(())
}

/// `wt[r][q] = d_q l_q[row + r]`, the weights of the four targets `row..row + 4`; `None`
/// when all are zero.
#[inline(always)]
fn weights<const B: usize>(l: &[&[f64]; B], d: &[f64; 4], row: usize) -> Option<[[f64; 4]; 4]> {
    let mut wt = [[0.0; 4]; 4];
    let mut any = false;
    for q in 0..B {
        let lr = &l[q][row..row + 4];
        for r in 0..4 {
            wt[r][q] = d[q] * lr[r];
            any |= wt[r][q] != 0.0;
        }
    }
    any.then_some(wt)
}

/// The four target columns of `dst` (`stride` apart) lose `Σ_q wt[r][q] l_q` on `rows`,
/// with `l_q` read at `src_off + row`.
#[inline(always)]
fn quad_update<const B: usize>(
    l: &[&[f64]; B],
    dst: &mut [f64],
    stride: usize,
    rows: std::ops::Range<usize>,
    src_off: usize,
    wt: &[[f64; 4]; 4],
) {
    let n = rows.len();
    let (t0, r) = dst.split_at_mut(stride);
    let (t1, r) = r.split_at_mut(stride);
    let (t2, t3) = r.split_at_mut(stride);
    let (t0, t1, t2, t3) = (
        &mut t0[rows.clone()],
        &mut t1[rows.clone()],
        &mut t2[rows.clone()],
        &mut t3[rows.start..rows.start + n],
    );
    let ls: [&[f64]; B] = l.map(|c| &c[src_off + rows.start..src_off + rows.start + n]);
    for i in 0..n {
        let lv: [f64; B] = std::array::from_fn(|q| ls[q][i]);
        let mut acc = [0.0; 4];
        for r in 0..4 {
            acc[r] = wt[r][0] * lv[0];
            for q in 1..B {
                acc[r] += wt[r][q] * lv[q];
            }
        }
        t0[i] -= acc[0];
        t1[i] -= acc[1];
        t2[i] -= acc[2];
        t3[i] -= acc[3];
    }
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

/// Forward substitution `L z = b` on one group's rows `y` (as one panel column).
#[inline(never)]
fn forward_group(g: &Group, blocks: &[Block], panel: &[Chunk], y: &mut [Chunk]) {
    let r4 = g.r4;
    for b in blocks {
        let (j0, j1, e1) = (b.j0, b.j1, b.e1);
        {
            let yf = y.as_flattened_mut();
            let pf = panel.as_flattened();
            for j in j0..j1 {
                let v = yf[j];
                let col = &pf[j * 4 * r4..(j + 1) * 4 * r4];
                for t in j + 1..j1 {
                    yf[t] -= col[t] * v;
                }
            }
        }
        let c_start = if b.lam_only { g.a4 + g.b4 } else { r4 };
        let mut v = [0.0; 4];
        v[..j1 - j0].copy_from_slice(&y.as_flattened()[j0..j1]);
        // Rows below the block start at the next chunk (a block that ends inside a chunk
        // is the group's last).
        let below = j1.div_ceil(4);
        let (head, tail) = y.split_at_mut(e1.max(below));
        let off = c_start.max(e1) - e1.max(below);
        with_block!(j1 - j0, panel, j0, r4, |ls| {
            let mut vb = ls.map(|_| 0.0);
            vb.copy_from_slice(&v[..ls.len()]);
            sub_rank(&mut head[below..], ls.map(|l| &l[below..e1]), vb);
            sub_rank(&mut tail[off..], ls.map(|l| &l[c_start.max(e1)..]), vb);
        });
    }
}

/// Backward substitution `Lᵀ x = z` on one group's rows `y`.
#[inline(never)]
fn backward_group(g: &Group, blocks: &[Block], panel: &[Chunk], y: &mut [Chunk]) {
    let r4 = g.r4;
    for b in blocks.iter().rev() {
        let (j0, j1, e1) = (b.j0, b.j1, b.e1);
        let c_start = if b.lam_only { g.a4 + g.b4 } else { r4 };
        let below = j1.div_ceil(4);
        let mut acc = [0.0; 4];
        with_block!(j1 - j0, panel, j0, r4, |ls| {
            let a = dots(ls.map(|l| &l[below..e1]), &y[below..e1]);
            let p = dots(ls.map(|l| &l[c_start.max(e1)..]), &y[c_start.max(e1)..]);
            for q in 0..a.len() {
                acc[q] = a[q] + p[q];
            }
        });
        let yf = y.as_flattened_mut();
        for q in 0..j1 - j0 {
            yf[j0 + q] -= acc[q];
        }
        let pf = panel.as_flattened();
        for j in (j0..j1).rev() {
            let col = &pf[j * 4 * r4..(j + 1) * 4 * r4];
            let mut s = 0.0;
            for t in j + 1..j1 {
                s += col[t] * yf[t];
            }
            yf[j] -= s;
        }
    }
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
        let mut blocks = Vec::new();
        let (mut start, mut off, mut max_r4) = (0, 0, 0);
        for k in 0..=n_stages {
            let lam = if k > 0 { nx } else { 0 };
            let m = lam + if k > 0 { nx } else { 0 } + if k < n_stages { nu } else { 0 };
            let next = if k < n_stages { nx } else { 0 };
            let (a4, b4, c4) = (chunks(m), chunks(next), chunks(np));
            let r4 = a4 + b4 + c4;
            let b0 = blocks.len();
            let mut j0 = 0;
            while j0 < m {
                let j1 = (j0 + 4).min(m);
                let lam_only = j1 <= lam;
                let e1 = if lam_only { chunks(lam + j1) } else { r4 };
                blocks.push(Block {
                    j0,
                    j1,
                    e1,
                    lam_only,
                });
                j0 = j1;
            }
            groups.push(Group {
                start,
                m,
                lam,
                next,
                a4,
                b4,
                c4,
                r4,
                mc: 4 * chunks(m),
                off,
                blocks: (b0, blocks.len()),
            });
            start += m;
            off += 4 * chunks(m) * r4;
            max_r4 = max_r4.max(r4);
        }
        let n = start + np;
        if n != pattern.n || n != signs.len() {
            return Err(FactorError::Symbolic(format!(
                "stage layout has {n} unknowns, the pattern {}",
                pattern.n
            )));
        }
        let q4 = chunks(nx) + chunks(np);
        let mut s = Self {
            dims,
            n,
            pos_p: start,
            groups,
            blocks,
            store: vec![[0.0; 4]; off],
            pp: vec![0.0; np * np],
            carry: vec![[0.0; 4]; 4 * q4 * q4],
            y: vec![[0.0; 4]; max_r4],
            d: vec![0.0; n],
            inv_d: vec![0.0; n],
            signs: signs.to_vec(),
            delta,
            eps,
            csc_target: Vec::new(),
        };
        s.map_pattern(pattern)?;
        Ok(s)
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
        let i = if r < g.start + g.m {
            r - g.start
        } else if r < g.start + g.m + g.next {
            4 * g.a4 + (r - g.start - g.m)
        } else if r >= self.pos_p {
            4 * (g.a4 + g.b4) + (r - self.pos_p)
        } else {
            return None;
        };
        // A λ column is structurally nonzero on λ, x and p rows only.
        let in_structure = j >= g.lam || i < 2 * g.lam || i >= 4 * (g.a4 + g.b4);
        in_structure.then_some(4 * (g.off + j * g.r4) + i)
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
        for (k, g) in self.groups.iter().enumerate() {
            let rp = 4 * g.r4;
            let panel = self.store[g.off..g.off + g.mc * g.r4].as_flattened_mut();
            panel[g.m * rp..].fill(0.0);
            let (row_b, row_c) = (4 * g.a4, 4 * (g.a4 + g.b4));
            if g.lam > 0 {
                let jac = &evals[k - 1].jac_f;
                for j in 0..g.lam {
                    let col = &mut panel[j * rp..(j + 1) * rp];
                    col.fill(0.0);
                    col[j] = diag[g.start + j];
                    col[g.lam + j] = -1.0;
                    col[row_c..row_c + np].copy_from_slice(&jac[j * nz + nx + nu..(j + 1) * nz]);
                }
            }
            // z-index of the first non-λ pivot: x_k for k ≥ 1, u_0 for k = 0.
            let z0 = if k == 0 { nx } else { 0 };
            let nt = g.m - g.lam;
            let h = &hc[k];
            for a in 0..nt {
                let j = g.lam + a;
                let za = z0 + a;
                let col = &mut panel[j * rp..(j + 1) * rp];
                col.fill(0.0);
                let hrow = &h[za * nz..(za + 1) * nz];
                col[j..g.m].copy_from_slice(&hrow[za..z0 + nt]);
                col[j] += diag[g.start + j];
                if k < n_stages {
                    let jac = &evals[k].jac_f;
                    for (jr, v) in col[row_b..row_b + nx].iter_mut().enumerate() {
                        *v = jac[jr * nz + za];
                    }
                }
                col[row_c..row_c + np].copy_from_slice(&hrow[nx + nu..]);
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
            let d = self.pivot(raw, self.pos_p + a, sign_hints, &mut info)?;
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

    fn pivot(
        &mut self,
        raw: f64,
        index: usize,
        sign_hints: bool,
        info: &mut FactorInfo,
    ) -> Result<f64, FactorError> {
        let d = regularise_pivot(
            raw,
            self.signs[index],
            sign_hints,
            self.delta,
            self.eps,
            info,
        );
        if !d.is_finite() {
            return Err(FactorError::ZeroPivot { index });
        }
        self.d[index] = d;
        self.inv_d[index] = 1.0 / d;
        Ok(d)
    }

    fn eliminate_group(
        &mut self,
        k: usize,
        sign_hints: bool,
        info: &mut FactorInfo,
    ) -> Result<(), FactorError> {
        let g = self.groups[k];
        let np = self.dims.np;
        let Self {
            store,
            pp,
            carry,
            d,
            inv_d,
            signs,
            blocks,
            groups,
            delta,
            eps,
            ..
        } = self;
        let (rp, c_start) = (4 * g.r4, g.a4 + g.b4);
        let q4 = g.b4 + g.c4;
        let qp = 4 * q4;
        let carry = carry[..qp * q4].as_flattened_mut();
        carry.fill(0.0);
        let panel = store[g.off..g.off + g.mc * g.r4].as_flattened_mut();
        for &Block {
            j0,
            j1,
            e1,
            lam_only,
        } in &blocks[g.blocks.0..g.blocks.1]
        {
            let bw = j1 - j0;
            let (_, tail) = panel.split_at_mut(j0 * rp);
            let (quad, rest) = tail.split_at_mut(4 * rp);
            let pivots = g.start + j0..g.start + j1;
            let piv = Pivots {
                signs: &signs[pivots.clone()],
                hints: sign_hints,
                delta: *delta,
                eps: *eps,
                d: &mut d[pivots.clone()],
                inv_d: &mut inv_d[pivots],
            };
            // A λ-only block reaches the λ columns after it and the x columns
            // x_0..x_{j1−1}, on those rows and the p rows; the carry only on p.
            let t_end = if lam_only { g.lam + j1 } else { g.m };
            let below = 4 * j1.div_ceil(4);
            let job = BlockJob {
                rp,
                below,
                row_end: 4 * e1,
                p_start: if lam_only { 4 * c_start } else { rp },
                t_quads: (4 * t_end.div_ceil(4)).saturating_sub(below) / 4,
                carry_q: (if lam_only { g.b4 } else { 0 }, q4),
                carry_row: 4 * g.a4,
            };
            by_width!(bw, process_block(j0, quad, rest, carry, piv, info, &job)).map_err(|j| {
                FactorError::ZeroPivot {
                    index: g.start + j0 + j,
                }
            })?;
        }
        // Into the next panel's λ columns (λ and p rows) and the p block.
        let (cb, cf) = (4 * g.b4, &*carry);
        if let Some(h) = groups.get(k + 1) {
            let (hp, h_row_c) = (4 * h.r4, 4 * (h.a4 + h.b4));
            let next_panel = store[h.off..h.off + g.next * h.r4].as_flattened_mut();
            for a in 0..g.next {
                let src = &cf[a * qp..(a + 1) * qp];
                let col = &mut next_panel[a * hp..(a + 1) * hp];
                for (x, v) in col[a..g.next].iter_mut().zip(&src[a..g.next]) {
                    *x += v;
                }
                for (x, v) in col[h_row_c..h_row_c + np].iter_mut().zip(&src[cb..cb + np]) {
                    *x += v;
                }
            }
        }
        for a in 0..np {
            let src = &cf[(cb + a) * qp..(cb + a + 1) * qp];
            for (x, v) in pp[a * np + a..(a + 1) * np]
                .iter_mut()
                .zip(&src[cb + a..cb + np])
            {
                *x += v;
            }
        }
        Ok(())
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

    fn solve(&mut self, rhs: &mut [f64]) {
        let np = self.dims.np;
        let pos_p = self.pos_p;
        let (store, pp, y) = (&self.store, &self.pp, &mut self.y);
        // A group's rows of the right-hand side, as one panel column.
        let gather = |g: &Group, rhs: &[f64], y: &mut [Chunk]| {
            let y = y[..g.r4].as_flattened_mut();
            y.fill(0.0);
            y[..g.m].copy_from_slice(&rhs[g.start..g.start + g.m]);
            let row_b = 4 * g.a4;
            y[row_b..row_b + g.next].copy_from_slice(&rhs[g.start + g.m..g.start + g.m + g.next]);
            let row_c = 4 * (g.a4 + g.b4);
            y[row_c..row_c + np].copy_from_slice(&rhs[pos_p..pos_p + np]);
        };
        // Forward: L z = b.
        for g in &self.groups {
            gather(g, rhs, y);
            let panel = &store[g.off..g.off + g.m * g.r4];
            let yv = &mut y[..g.r4];
            forward_group(g, &self.blocks[g.blocks.0..g.blocks.1], panel, yv);
            let yf = yv.as_flattened();
            rhs[g.start..g.start + g.m].copy_from_slice(&yf[..g.m]);
            let row_b = 4 * g.a4;
            rhs[g.start + g.m..g.start + g.m + g.next].copy_from_slice(&yf[row_b..row_b + g.next]);
            let row_c = 4 * (g.a4 + g.b4);
            rhs[pos_p..pos_p + np].copy_from_slice(&yf[row_c..row_c + np]);
        }
        for a in 0..np {
            let v = rhs[pos_p + a];
            for b in a + 1..np {
                rhs[pos_p + b] -= pp[a * np + b] * v;
            }
        }
        // Diagonal.
        for (x, inv) in rhs.iter_mut().zip(&self.inv_d) {
            *x *= inv;
        }
        // Backward: Lᵀ x = z.
        for a in (0..np).rev() {
            let mut acc = 0.0;
            for b in a + 1..np {
                acc += pp[a * np + b] * rhs[pos_p + b];
            }
            rhs[pos_p + a] -= acc;
        }
        for g in self.groups.iter().rev() {
            gather(g, rhs, y);
            let panel = &store[g.off..g.off + g.m * g.r4];
            let yv = &mut y[..g.r4];
            backward_group(g, &self.blocks[g.blocks.0..g.blocks.1], panel, yv);
            rhs[g.start..g.start + g.m].copy_from_slice(&yv.as_flattened()[..g.m]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::functions::Stage;
    use crate::functions::StageEval;
    use crate::kkt::{BandedLdlt, KktLayout};

    /// A deterministic pseudo-random sequence in [-1, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// Random stage blocks: symmetric Hessians (diagonally dominant, or indefinite), dense
    /// Jacobians, and the interior-point diagonal.
    fn random_parts(
        dims: OcpDims,
        seed: u64,
        definite: bool,
        dual_diag: f64,
    ) -> (KktLayout, Vec<Vec<f64>>, Vec<StageEval>, Vec<f64>) {
        let mut rng = Lcg(seed);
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
                *v = rng.next() * 0.6 / (dims.nx + dims.nu) as f64;
            }
            let mut h = vec![0.0; nz * nz];
            for a in 0..nz {
                for b in a..nz {
                    let v = rng.next() * 0.3;
                    h[a * nz + b] = v;
                    h[b * nz + a] = v;
                }
                h[a * nz + a] += if definite { 3.0 } else { rng.next() * 2.0 };
            }
            hc.push(h);
        }
        let diag = layout
            .signs
            .iter()
            .map(|&s| {
                if s > 0 {
                    0.5 + rng.next().abs()
                } else {
                    dual_diag * (1.0 + rng.next().abs())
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
                let mut rng = Lcg(99);
                let rhs: Vec<f64> = (0..layout.n).map(|_| rng.next()).collect();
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
        let mut rng = Lcg(3);
        let rhs: Vec<f64> = (0..layout.n).map(|_| rng.next()).collect();
        let residual = |f: &mut dyn KktFactor| {
            let mut x = rhs.clone();
            f.solve(&mut x);
            let mut kx = vec![0.0; layout.n];
            pattern.sym_matvec(&values, &x, &mut kx);
            (0..layout.n).fold(0.0_f64, |m, i| m.max((kx[i] - rhs[i]).abs()))
        };
        let (rb, rs) = (residual(&mut banded), residual(&mut staged));
        assert!(
            rs <= 2.0 * rb + 1e-12,
            "stagewise {rs:.2e}, banded {rb:.2e}"
        );
        assert!(rs < 1e-5);
    }
}
