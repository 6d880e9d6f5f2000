//! Why a solve stopped. Every status comes with the best iterate found.

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Status {
    /// The scaled KKT residual is at most `tol`.
    Converged,
    /// The iteration limit was reached (in real-time iteration this is the normal outcome).
    #[default]
    MaxIterations,
    /// The wall-time limit was reached.
    MaxTime,
    /// The linearised constraints admit no solution (the QP is infeasible).
    Infeasible,
    /// The factorisation, the QP or the line search failed numerically.
    NumericalFailure,
}

impl Status {
    /// `true` for [`Status::Converged`].
    #[must_use]
    pub fn is_converged(self) -> bool {
        self == Self::Converged
    }
}
