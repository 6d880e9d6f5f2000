//! Factorisation of the KKT matrix behind one trait, so that backends can be swapped and
//! checked against each other: the stage-structured LDLᵀ (default), the banded LDLᵀ, and
//! faer's sparse LDLᵀ with dynamic regularisation, symbolic analysis once per pattern,
//! natural (stage-interleaved) ordering, and a workspace allocated at set-up. The trait,
//! its result and error types live in [`super::traits`] (re-exported here); this file
//! holds faer's backend and the dispatcher [`KktBackend`] over all three.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LdltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky, supernodal,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::assembly::{KktParts, KktPattern};
use super::banded::BandedLdlt;
use super::stagewise::StagewiseLdlt;
pub use super::traits::{FactorError, FactorInfo, KktFactor};

/// faer's sparse LDLᵀ.
pub struct FaerLdlt {
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    signs: Vec<i8>,
    delta: f64,
    eps: f64,
}

impl std::fmt::Debug for FaerLdlt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaerLdlt")
            .field("n", &self.signs.len())
            .field("a_nnz", &self.row_idx.len())
            .field("l_nnz", &self.l_values.len())
            .finish_non_exhaustive()
    }
}

impl FaerLdlt {
    /// Symbolic analysis of `pattern` (once per problem structure).
    ///
    /// # Errors
    /// [`FactorError::Symbolic`] when faer rejects the pattern.
    pub fn new(
        pattern: &KktPattern,
        signs: &[i8],
        supernodal: bool,
        delta: f64,
        eps: f64,
    ) -> Result<Self, FactorError> {
        let n = pattern.n;
        // With the identity ordering faer's symbolic analysis reads the pattern as an
        // upper triangle, whatever `side` says: hand it the transpose of our lower pattern.
        let (up_ptr, up_idx) = transpose_pattern(n, &pattern.col_ptr, &pattern.row_idx);
        let symb = SymbolicSparseColMatRef::new_checked(n, n, &up_ptr, None, &up_idx);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if supernodal {
                SupernodalThreshold::FORCE_SUPERNODAL
            } else {
                SupernodalThreshold::FORCE_SIMPLICIAL
            },
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(symb, Side::Lower, SymmetricOrdering::Identity, params)
                .map_err(|e| FactorError::Symbolic(format!("{e:?}")))?;
        let mem = MemBuffer::new(StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]));
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self {
            col_ptr: pattern.col_ptr.clone(),
            row_idx: pattern.row_idx.clone(),
            symbolic,
            l_values,
            mem,
            signs: signs.to_vec(),
            delta,
            eps,
        })
    }

    /// Number of stored entries of the factor L.
    #[must_use]
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }
}

impl KktFactor for FaerLdlt {
    fn factor(&mut self, values: &[f64], sign_hints: bool) -> Result<FactorInfo, FactorError> {
        let n = self.signs.len();
        let symb = SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(symb, values);
        let reg = LdltRegularization {
            dynamic_regularization_signs: if sign_hints { Some(&self.signs) } else { None },
            dynamic_regularization_delta: self.delta,
            // Without sign hints only (numerically) exact zeros are replaced, so that D
            // keeps the signs that tell the inertia.
            dynamic_regularization_epsilon: if sign_hints {
                self.eps
            } else {
                f64::MIN_POSITIVE
            },
        };
        let stack = MemStack::new(&mut self.mem);
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(s) => {
                let info = supernodal::factorize_supernodal_numeric_ldlt(
                    &mut self.l_values,
                    a,
                    reg,
                    s,
                    Par::Seq,
                    stack,
                    Default::default(),
                )
                .map_err(|e| match e {
                    faer::linalg::cholesky::ldlt::factor::LdltError::ZeroPivot { index } => {
                        FactorError::ZeroPivot { index }
                    }
                })?;
                let factor = supernodal::SupernodalLdltRef::new(s, &self.l_values);
                // Read D: a pivot replaced by dynamic regularisation is exactly ±δ.
                let (mut negative, mut replaced) = (0, 0);
                for sn in 0..s.n_supernodes() {
                    let block = factor.supernode(sn).val();
                    for j in 0..block.ncols() {
                        let d = block[(j, j)];
                        if d < 0.0 {
                            negative += 1;
                        }
                        #[allow(clippy::float_cmp)] // a replaced pivot is exactly ±δ
                        if d.abs() == self.delta {
                            replaced += 1;
                        }
                    }
                }
                let _ = info;
                Ok(FactorInfo {
                    dynamic_reg_count: replaced,
                    negative_pivots: Some(negative),
                })
            }
            SymbolicCholeskyRaw::Simplicial(_) => {
                self.symbolic
                    .factorize_numeric_ldlt(
                        &mut self.l_values,
                        a,
                        Side::Lower,
                        reg,
                        Par::Seq,
                        stack,
                        Default::default(),
                    )
                    .map_err(|e| match e {
                        faer::linalg::cholesky::ldlt::factor::LdltError::ZeroPivot { index } => {
                            FactorError::ZeroPivot { index }
                        }
                    })?;
                // The simplicial path of faer does not report the count.
                Ok(FactorInfo::default())
            }
        }
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        let ldlt = LdltRef::new(&self.symbolic, &self.l_values);
        let rhs = MatMut::from_column_major_slice_mut(rhs, n, 1);
        ldlt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.mem));
    }
}

/// The CSC pattern of the transpose (rows sorted within each column).
fn transpose_pattern(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut count = vec![0usize; n + 1];
    for &r in row_idx {
        count[r + 1] += 1;
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let mut next = count.clone();
    let mut idx = vec![0usize; row_idx.len()];
    for c in 0..n {
        for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
            idx[next[r]] = c;
            next[r] += 1;
        }
    }
    (count, idx)
}

/// The backend chosen in [`crate::Settings::linear_solver`].
#[derive(Debug)]
pub enum KktBackend {
    /// faer's sparse LDLᵀ.
    Faer(FaerLdlt),
    /// The banded-plus-border LDLᵀ.
    Banded(BandedLdlt),
    /// The stage-structured LDLᵀ.
    Stagewise(StagewiseLdlt),
}

impl KktFactor for KktBackend {
    fn factor(&mut self, values: &[f64], sign_hints: bool) -> Result<FactorInfo, FactorError> {
        match self {
            Self::Faer(f) => f.factor(values, sign_hints),
            Self::Banded(f) => f.factor(values, sign_hints),
            Self::Stagewise(f) => f.factor(values, sign_hints),
        }
    }

    fn factor_parts(
        &mut self,
        parts: &KktParts<'_>,
        values: &mut [f64],
        sign_hints: bool,
    ) -> Result<FactorInfo, FactorError> {
        match self {
            Self::Faer(f) => f.factor_parts(parts, values, sign_hints),
            Self::Banded(f) => f.factor_parts(parts, values, sign_hints),
            Self::Stagewise(f) => f.factor_parts(parts, values, sign_hints),
        }
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        match self {
            Self::Faer(f) => f.solve(rhs),
            Self::Banded(f) => f.solve(rhs),
            Self::Stagewise(f) => f.solve(rhs),
        }
    }
}
