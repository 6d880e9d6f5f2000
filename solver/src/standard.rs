//! Standard OCPs of the MPC literature, written as any user would write a model: the
//! problems the solver was *not* tuned for, so that its speed and robustness can be shown
//! on them (the peer comparison of `benches/peer`, instance format version 2 in
//! `docs/instance-format.md`).
//!
//! Both costs are linear least squares around a reference,
//!
//! ```text
//! J = Σ_{k=0..N−1} ( ‖x_k − x_ref‖²_q + ‖u_k‖²_r ) + ‖x_N − x_ref‖²_q,   ‖a‖²_q = Σ_i q_i a_i²,
//! ```
//!
//! written as `½‖r‖²` with `r_i = √(2 q_i) (x_i − x_ref,i)`, so the Gauss-Newton Hessian is
//! exact; the dynamics are `rk4_steps` explicit RK4 steps of `h = δ / rk4_steps` per
//! shooting interval `δ`, the input held.

use crate::discretize::rk4_step;
use crate::problem::{Bounds, OcpDims, OcpModel, Scalar};

/// `max(rk4_steps, 1)` RK4 steps of `h = dt_secs / max(rk4_steps, 1)` of `ẋ = f(x)` from
/// `x` into `x_next`, for a model of `N` states. Slices of another length (which the solver
/// never passes: it sizes them by [`OcpDims::nx`]) have no next state: `x_next` is all NaN,
/// which the solver reports as a failed evaluation.
fn rk4_substeps<T: Scalar, const N: usize>(
    x: &[T],
    dt_secs: f64,
    rk4_steps: usize,
    mut f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T],
) {
    let (Ok(x), Ok(out)) = (
        <&[T; N]>::try_from(x),
        <&mut [T; N]>::try_from(&mut *x_next),
    ) else {
        x_next.fill(T::from(f64::NAN));
        return;
    };
    let h = dt_secs / rk4_steps.max(1) as f64;
    let mut cur = *x;
    for _ in 0..rk4_steps.max(1) {
        let mut next = [T::zero(); N];
        rk4_step(&cur, h, &mut f, &mut next);
        cur = next;
    }
    *out = cur;
}

/// `r_i = √(2 w_i) (v_i − ref_i)`, the least-squares form of `‖v − ref‖²_w`.
fn weighted_residual<T: Scalar>(v: &[T], reference: &[f64], w: &[f64], r: &mut [T]) {
    for i in 0..v.len() {
        r[i] = (v[i] - reference[i]) * (2.0 * w[i]).sqrt();
    }
}

/// The hanging chain of masses (Wirsching, Bock and Diehl 2006; the benchmark of the
/// acados, HPIPM and FATROP papers, as acados's `chain_mass` example poses it).
///
/// `M = (NX + 3) / 6` free masses hang from an anchor at the origin; masses `1..M−1` move
/// freely, the last one is moved by its velocity `u ∈ R³`. State
/// `x = [p_1, …, p_M, v_1, …, v_{M−1}]` (`NX = 6(M−1) + 3`). With `p_0 = 0` and the
/// spring force `F_i = D (1 − L / ‖p_i − p_{i−1}‖)(p_i − p_{i−1})`, `i = 1..M`:
///
/// ```text
/// ṗ_j = v_j,   v̇_j = (F_{j+1} − F_j) / m − [0, 0, g]   (j = 1..M−1),   ṗ_M = u
/// ```
///
/// Bounds: `|u_i| ≤ max_input`; the wall `y(p_j) ≥ wall_y_m` for every `j = 1..M`.
#[derive(Debug, Clone, PartialEq)]
pub struct HangingChain<const NX: usize> {
    /// Horizon N.
    pub horizon: usize,
    /// Shooting interval δ, s.
    pub dt_secs: f64,
    /// RK4 steps per interval (≥ 1).
    pub rk4_steps: usize,
    /// Mass of each free mass `m`, kg.
    pub mass_kg: f64,
    /// Spring constant `D`, N/m.
    pub spring_constant: f64,
    /// Rest length of each spring `L`, m.
    pub rest_length_m: f64,
    /// Gravity `g`, m/s².
    pub gravity: f64,
    /// The wall's `y`, m.
    pub wall_y_m: f64,
    /// Bound on each velocity component of the controlled end, m/s.
    pub max_input: f64,
    /// Reference state.
    pub x_ref: [f64; NX],
    /// State weights `q`.
    pub q: [f64; NX],
    /// Input weights `r`.
    pub r: [f64; 3],
}

impl<const NX: usize> HangingChain<NX> {
    /// Number of free masses `M` (the anchor not counted).
    pub const MASSES: usize = (NX + 3) / 6;

    /// `true` when `NX = 6(M−1) + 3` for some `M ≥ 2`.
    #[must_use]
    pub const fn valid_width() -> bool {
        NX >= 9 && (NX + 3).is_multiple_of(6)
    }

    /// The continuous dynamics `ẋ = f(x, u)`.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xd: &mut [T]) {
        let m = Self::MASSES;
        let k_over_m = self.spring_constant / self.mass_kg;
        let pos = |j: usize, c: usize| {
            if j == 0 {
                T::zero()
            } else {
                x[3 * (j - 1) + c]
            }
        };
        // Positions: ṗ_j = v_j (intermediate masses), ṗ_M = u.
        for j in 1..m {
            for c in 0..3 {
                xd[3 * (j - 1) + c] = x[3 * m + 3 * (j - 1) + c];
            }
        }
        for c in 0..3 {
            xd[3 * (m - 1) + c] = u[c];
        }
        // Accelerations of the intermediate masses: gravity, then each spring's pull.
        for j in 1..m {
            let a = 3 * m + 3 * (j - 1);
            xd[a] = T::zero();
            xd[a + 1] = T::zero();
            xd[a + 2] = T::from(-self.gravity);
        }
        for i in 1..=m {
            let d = [
                pos(i, 0) - pos(i - 1, 0),
                pos(i, 1) - pos(i - 1, 1),
                pos(i, 2) - pos(i - 1, 2),
            ];
            let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let scale = (T::one() - norm.recip() * self.rest_length_m) * k_over_m;
            for c in 0..3 {
                let f = d[c] * scale;
                if i < m {
                    xd[3 * m + 3 * (i - 1) + c] -= f;
                }
                if i > 1 {
                    xd[3 * m + 3 * (i - 2) + c] += f;
                }
            }
        }
    }

    /// Input bounds `±max_input` and the wall on every position's `y`.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let mut lb = [f64::NEG_INFINITY; NX];
        for j in 0..Self::MASSES {
            lb[3 * j + 1] = self.wall_y_m;
        }
        let u = self.max_input;
        Bounds::unbounded(&self.dims())
            .with_state_bounds(&lb, &[f64::INFINITY; NX])
            .with_input_bounds(&[-u; 3], &[u; 3])
    }
}

impl<const NX: usize> OcpModel for HangingChain<NX> {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: NX,
            nu: 3,
            nr: NX + 3,
            nr_terminal: NX,
            ..Default::default()
        }
    }

    fn dynamics<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _param: &[f64],
        x_next: &mut [T],
    ) {
        rk4_substeps::<T, NX>(
            x,
            self.dt_secs,
            self.rk4_steps,
            |x, xd| self.xdot(x, u, xd),
            x_next,
        );
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _param: &[f64],
        r: &mut [T],
    ) {
        let (rx, ru) = r.split_at_mut(NX);
        weighted_residual(x, &self.x_ref, &self.q, rx);
        weighted_residual(u, &[0.0; 3], &self.r, ru);
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], _p: &[T], _param: &[f64], r: &mut [T]) {
        weighted_residual(x, &self.x_ref, &self.q, r);
    }

    fn residuals_affine(&self) -> bool {
        true
    }
}

/// The pendulum on a cart (acados's getting-started problem). State `x = [s, θ, ṡ, θ̇]`
/// with `θ = 0` upright, input the force `F`; with `Δ = M_c + m − m cos²θ`:
///
/// ```text
/// s̈ = (−m l sinθ θ̇² + m g cosθ sinθ + F) / Δ
/// θ̈ = (−m l cosθ sinθ θ̇² + F cosθ + (M_c + m) g sinθ) / (l Δ)
/// ```
///
/// Bounds: `|F| ≤ max_force_n`.
#[derive(Debug, Clone, PartialEq)]
pub struct PendulumOnCart {
    /// Horizon N.
    pub horizon: usize,
    /// Shooting interval δ, s.
    pub dt_secs: f64,
    /// RK4 steps per interval (≥ 1).
    pub rk4_steps: usize,
    /// Cart mass `M_c`, kg.
    pub cart_mass_kg: f64,
    /// Pole mass `m`, kg.
    pub pole_mass_kg: f64,
    /// Pole length `l`, m.
    pub length_m: f64,
    /// Gravity `g`, m/s².
    pub gravity: f64,
    /// Force bound, N.
    pub max_force_n: f64,
    /// Reference state.
    pub x_ref: [f64; 4],
    /// State weights `q`.
    pub q: [f64; 4],
    /// Input weight `r`.
    pub r: [f64; 1],
}

impl PendulumOnCart {
    /// The continuous dynamics `ẋ = f(x, u)`.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xd: &mut [T]) {
        let (mc, m, l, g) = (
            self.cart_mass_kg,
            self.pole_mass_kg,
            self.length_m,
            self.gravity,
        );
        let (s, c) = (x[1].sin(), x[1].cos());
        let w2 = x[3] * x[3];
        let delta = -(c * c * m) + (mc + m);
        xd[0] = x[2];
        xd[1] = x[3];
        xd[2] = (-(s * w2 * (m * l)) + c * s * (m * g) + u[0]) / delta;
        xd[3] = (-(c * s * w2 * (m * l)) + u[0] * c + s * ((mc + m) * g)) / (delta * l);
    }

    /// `|F| ≤ max_force_n`.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        Bounds::unbounded(&self.dims()).with_input_bounds(&[-self.max_force_n], &[self.max_force_n])
    }
}

impl OcpModel for PendulumOnCart {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: 4,
            nu: 1,
            nr: 5,
            nr_terminal: 4,
            ..Default::default()
        }
    }

    fn dynamics<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _param: &[f64],
        x_next: &mut [T],
    ) {
        rk4_substeps::<T, 4>(
            x,
            self.dt_secs,
            self.rk4_steps,
            |x, xd| self.xdot(x, u, xd),
            x_next,
        );
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _param: &[f64],
        r: &mut [T],
    ) {
        let (rx, ru) = r.split_at_mut(4);
        weighted_residual(x, &self.x_ref, &self.q, rx);
        weighted_residual(u, &[0.0], &self.r, ru);
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], _p: &[T], _param: &[f64], r: &mut [T]) {
        weighted_residual(x, &self.x_ref, &self.q, r);
    }

    fn residuals_affine(&self) -> bool {
        true
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // bounds copied, not computed
mod tests {
    use super::*;

    fn chain3() -> HangingChain<15> {
        let mut q = [1.0; 15];
        q[6..9].fill(3.0);
        HangingChain {
            horizon: 4,
            dt_secs: 0.2,
            rk4_steps: 2,
            mass_kg: 0.033,
            spring_constant: 1.0,
            rest_length_m: 0.033,
            gravity: 9.81,
            wall_y_m: -0.05,
            max_input: 1.0,
            x_ref: [0.0; 15],
            q,
            r: [0.01; 3],
        }
    }

    /// A straight horizontal chain with every spring stretched by the same amount pulls
    /// each intermediate mass equally from both sides: only gravity is left.
    #[test]
    fn an_evenly_stretched_chain_feels_only_gravity() {
        let c = chain3();
        let mut x = [0.0; 15];
        for j in 0..3 {
            x[3 * j] = 0.1 * (j + 1) as f64;
        }
        let mut xd = [0.0; 15];
        c.xdot(&x, &[0.3, -0.2, 0.1], &mut xd);
        assert_eq!(&xd[6..9], &[0.3, -0.2, 0.1]);
        for j in 0..2 {
            let a = &xd[9 + 3 * j..12 + 3 * j];
            assert!(a[0].abs() < 1e-12 && a[1].abs() < 1e-12, "{a:?}");
            assert!((a[2] + 9.81).abs() < 1e-12, "{a:?}");
        }
    }

    /// One spring alone: mass 1 displaced from the anchor along x by `d` with mass 2 on top
    /// of it is pulled back by `D (1 − L/d) d / m` (Hooke's law of a spring of rest length L).
    #[test]
    fn a_stretched_spring_pulls_with_hookes_force() {
        let c = chain3();
        let d = 0.2;
        let mut x = [0.0; 15];
        x[0] = d; // p_1
        x[3] = d; // p_2 straight above p_1 at the rest length: no force
        x[5] = c.rest_length_m;
        x[6] = d;
        x[8] = 2.0 * c.rest_length_m; // p_3 above p_2 by L: no force
        let mut xd = [0.0; 15];
        c.xdot(&x, &[0.0; 3], &mut xd);
        let expected = -c.spring_constant * (1.0 - c.rest_length_m / d) * d / c.mass_kg;
        assert!((xd[9] - expected).abs() < 1e-12, "{} vs {expected}", xd[9]);
        assert!((xd[11] + 9.81).abs() < 1e-12);
        assert!(xd[12].abs() < 1e-12 && (xd[14] + 9.81).abs() < 1e-12);
    }

    #[test]
    fn chain_widths_and_bounds() {
        assert!(HangingChain::<15>::valid_width() && HangingChain::<33>::valid_width());
        assert!(!HangingChain::<16>::valid_width() && !HangingChain::<3>::valid_width());
        assert_eq!(HangingChain::<33>::MASSES, 6);
        let b = chain3().bounds();
        assert_eq!(b.x_lb[1][1], -0.05);
        assert_eq!(b.x_lb[1][4], -0.05);
        assert_eq!(b.x_lb[1][7], -0.05);
        assert_eq!(b.x_lb[1][10], f64::NEG_INFINITY);
        assert_eq!(b.u_ub[0], vec![1.0; 3]);
    }

    /// Upright at rest is an equilibrium; tipped by a small angle, the pole falls away from
    /// upright with `θ̈ ≈ (M_c + m) g θ / (l M_c)` (the linearisation).
    #[test]
    fn the_pendulum_falls_from_upright() {
        let p = PendulumOnCart {
            horizon: 2,
            dt_secs: 0.05,
            rk4_steps: 1,
            cart_mass_kg: 1.0,
            pole_mass_kg: 0.1,
            length_m: 0.8,
            gravity: 9.81,
            max_force_n: 80.0,
            x_ref: [0.0; 4],
            q: [1.0; 4],
            r: [1.0],
        };
        let mut xd = [1.0; 4];
        p.xdot(&[0.0; 4], &[0.0], &mut xd);
        assert_eq!(xd, [0.0; 4]);
        let th: f64 = 1e-6;
        p.xdot(&[0.0, th, 0.0, 0.0], &[0.0], &mut xd);
        let lin: f64 = (1.1 * 9.81) * th / (0.8 * 1.0);
        assert!(
            (xd[3] - lin).abs() < 1e-9 * lin.abs() + 1e-15,
            "{} vs {lin}",
            xd[3]
        );
    }
}
