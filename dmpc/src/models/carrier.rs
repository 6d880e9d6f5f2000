//! What the platform's OCP needs of its carrier ([`Carrier`]): the paper's unicycle
//! ([`Unicycle`]) or the surface vessel at sea ([`Usv`]). Both have their position
//! `q = [x, y]` first in the state and two inputs (`[v, ω]`, or `[X, N]`).

use solver::Scalar;

use super::{Unicycle, Usv};

/// Input width of every carrier (the unicycle's `[v, ω]`, the vessel's `[X, N]`).
pub const NU: usize = 2;

/// A carrier model the platform's OCP runs on: its RK4 step `x⁺ = F(x, u)` held over
/// `δ_s`, its boxes, and, where it has them, the step's derivatives in closed form (the
/// solver takes them from dual numbers otherwise).
pub trait Carrier: Clone + std::fmt::Debug + 'static {
    /// State width; the state starts with the position `[x, y]` and the heading `ψ`.
    const NX: usize;

    /// One RK4 step with the input held over `dt_secs`.
    fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]);

    /// `x⁺` and `∂x⁺/∂(x, u)` (row `j` at `jac[j * stride..]`) in closed form; `false`
    /// (nothing written) when the carrier has no closed form.
    fn step_jacobian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        x_next: &mut [f64],
        jac: &mut [f64],
        stride: usize,
    ) -> bool {
        let _ = (x, u, dt_secs, x_next, jac, stride);
        false
    }

    /// `Σ_j λ_j ∇²x⁺_j` over `(x, u)` added into `hess` (row stride `stride`) in closed
    /// form; `false` (nothing written) when the carrier has no closed form.
    fn step_hessian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        lambda: &[f64],
        hess: &mut [f64],
        stride: usize,
    ) -> bool {
        let _ = (x, u, dt_secs, lambda, hess, stride);
        false
    }

    /// State box `(lb, ub)`, width [`Self::NX`]: the arena in position.
    fn state_box(&self) -> (Vec<f64>, Vec<f64>);

    /// Input box `(lb, ub)`, width [`NU`].
    fn input_box(&self) -> ([f64; NU], [f64; NU]);
}

impl Carrier for Unicycle {
    const NX: usize = super::unicycle::NX;

    fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        Unicycle::step(self, x, u, dt_secs, x_next);
    }

    /// [`Unicycle::step_jacobian`].
    fn step_jacobian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        x_next: &mut [f64],
        jac: &mut [f64],
        stride: usize,
    ) -> bool {
        Unicycle::step_jacobian(self, x, u, dt_secs, x_next, jac, stride);
        true
    }

    /// [`Unicycle::step_hessian`].
    fn step_hessian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        lambda: &[f64],
        hess: &mut [f64],
        stride: usize,
    ) -> bool {
        Unicycle::step_hessian(self, x, u, dt_secs, lambda, hess, stride);
        true
    }

    fn state_box(&self) -> (Vec<f64>, Vec<f64>) {
        let (lb, ub) = self.state_bounds();
        (lb.to_vec(), ub.to_vec())
    }

    fn input_box(&self) -> ([f64; NU], [f64; NU]) {
        self.input_bounds()
    }
}

impl Carrier for Usv {
    const NX: usize = super::usv::NX;

    fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        Usv::step(self, x, u, dt_secs, x_next);
    }

    fn state_box(&self) -> (Vec<f64>, Vec<f64>) {
        let (lb, ub) = self.state_bounds();
        (lb.to_vec(), ub.to_vec())
    }

    fn input_box(&self) -> ([f64; NU], [f64; NU]) {
        self.input_bounds()
    }
}
