//! The platform carrier as a unicycle (MODEL.md §2.2): state `[px, py, ψ]`, input `[v, ω]`,
//! `ṗx = v cosψ`, `ṗy = v sinψ`, `ψ̇ = ω`.

use solver::Scalar;
use solver::discretize::rk4_step_or_nan;

/// State dimension.
pub const NX: usize = 3;
/// Input dimension.
pub const NU: usize = 2;

/// Parameters and limits of the unicycle carrier.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Unicycle {
    /// Speed bound |v|, m/s.
    pub max_speed: f64,
    /// Turn-rate bound |ω|, rad/s.
    pub max_turn_rate: f64,
    /// Arena half-width: |px|, |py| ≤ this, m.
    pub arena_half_width: f64,
    /// Mass (for kinetic energy), kg.
    pub mass_kg: f64,
}

impl Default for Unicycle {
    fn default() -> Self {
        Self {
            max_speed: 1.0,
            max_turn_rate: 2.0,
            arena_half_width: 1.5,
            mass_kg: 50.0,
        }
    }
}

impl Unicycle {
    /// Continuous dynamics.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        xdot[0] = u[0] * x[2].cos();
        xdot[1] = u[0] * x[2].sin();
        xdot[2] = u[1];
    }

    /// One RK4 step with the input held.
    pub fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        rk4_step_or_nan::<T, NX>(x, dt_secs, |x, xd| self.xdot(x, u, xd), x_next);
    }

    /// One RK4 step ([`Self::step`]) in closed form, with its Jacobian.
    ///
    /// With the input held, the heading at the four RK4 stage points is
    /// `ψ_1 = ψ`, `ψ_2 = ψ_3 = ψ + hω/2`, `ψ_4 = ψ + hω`, independent of the position, so
    ///
    /// ```text
    /// px⁺ = px + (h/6) v C,  C = cos ψ_1 + 4 cos ψ_2 + cos ψ_4
    /// py⁺ = py + (h/6) v S,  S = sin ψ_1 + 4 sin ψ_2 + sin ψ_4
    /// ψ⁺  = ψ + h ω
    /// ```
    ///
    /// Writes `x_next` (the same operations as [`Self::step`] in `f64`, so the same value
    /// to the last bit) and `∂x_next/∂(x, u)` into `jac`, row `j` at `jac[j * stride..]`
    /// (`NX` state columns, then `NU` input columns; other columns are left untouched):
    ///
    /// ```text
    /// ∂px⁺/∂ψ = −(h/6) v S    ∂px⁺/∂v = (h/6) C    ∂px⁺/∂ω = −(h/6) v h (2 sin ψ_2 + sin ψ_4)
    /// ∂py⁺/∂ψ =  (h/6) v C    ∂py⁺/∂v = (h/6) S    ∂py⁺/∂ω =  (h/6) v h (2 cos ψ_2 + cos ψ_4)
    /// ```
    pub fn step_jacobian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        x_next: &mut [f64],
        jac: &mut [f64],
        stride: usize,
    ) {
        let t = StagePoints::new(x[2], u, dt_secs);
        let (v, h, g) = (u[0], dt_secs, dt_secs / 6.0);
        // `rk4_step`'s accumulation, term by term (k_2 = k_3).
        let acc = |a1: f64, a2: f64, a4: f64| {
            let mut acc = v * a1;
            acc += (v * a2) * 2.0;
            acc += (v * a2) * 2.0;
            acc += v * a4;
            acc
        };
        x_next[0] = x[0] + h * acc(t.c[0], t.c[1], t.c[2]) / 6.0;
        x_next[1] = x[1] + h * acc(t.s[0], t.s[1], t.s[2]) / 6.0;
        let mut psi = u[1];
        psi += u[1] * 2.0;
        psi += u[1] * 2.0;
        psi += u[1];
        x_next[2] = x[2] + h * psi / 6.0;
        let (c, s) = (t.sum_c(), t.sum_s());
        let (cw, sw) = (2.0 * t.c[1] + t.c[2], 2.0 * t.s[1] + t.s[2]);
        let rows = [
            [1.0, 0.0, -g * v * s, g * c, -g * v * h * sw],
            [0.0, 1.0, g * v * c, g * s, g * v * h * cw],
            [0.0, 0.0, 1.0, 0.0, h],
        ];
        for (j, row) in rows.iter().enumerate() {
            jac[j * stride..j * stride + NX + NU].copy_from_slice(row);
        }
    }

    /// Adds `λ_0 ∇²px⁺ + λ_1 ∇²py⁺` of [`Self::step_jacobian`]'s closed form to `hess`
    /// (row-major with row stride `stride`, over `(x, u)` first; `ψ⁺` is linear). Only
    /// `(ψ, v, ω)` enter, with `g = h/6`:
    ///
    /// ```text
    /// ∇²px⁺ = g [ −vC   −S    −vh C_ω ;  −S  0  −h S_ω ;  −vh C_ω  −h S_ω  −v h² (cos ψ_2 + cos ψ_4) ]
    /// ∇²py⁺ = g [ −vS    C    −vh S_ω ;   C  0   h C_ω ;  −vh S_ω   h C_ω  −v h² (sin ψ_2 + sin ψ_4) ]
    /// ```
    ///
    /// (rows and columns in the order `ψ, v, ω`; `C_ω = 2 cos ψ_2 + cos ψ_4`,
    /// `S_ω = 2 sin ψ_2 + sin ψ_4`).
    pub fn step_hessian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        lambda: &[f64],
        hess: &mut [f64],
        stride: usize,
    ) {
        let t = StagePoints::new(x[2], u, dt_secs);
        let (v, h, g) = (u[0], dt_secs, dt_secs / 6.0);
        let (c, s) = (t.sum_c(), t.sum_s());
        let (cw, sw) = (2.0 * t.c[1] + t.c[2], 2.0 * t.s[1] + t.s[2]);
        let (cww, sww) = (t.c[1] + t.c[2], t.s[1] + t.s[2]);
        let hx = [
            [-v * c, -s, -v * h * cw],
            [-s, 0.0, -h * sw],
            [-v * h * cw, -h * sw, -v * h * h * cww],
        ];
        let hy = [
            [-v * s, c, -v * h * sw],
            [c, 0.0, h * cw],
            [-v * h * sw, h * cw, -v * h * h * sww],
        ];
        let (l0, l1) = (g * lambda[0], g * lambda[1]);
        const IDX: [usize; 3] = [2, 3, 4];
        for (a, &ia) in IDX.iter().enumerate() {
            for (b, &ib) in IDX.iter().enumerate() {
                hess[ia * stride + ib] += l0 * hx[a][b] + l1 * hy[a][b];
            }
        }
    }

    /// State bounds: the arena in position, heading free.
    #[must_use]
    pub fn state_bounds(&self) -> ([f64; NX], [f64; NX]) {
        let a = self.arena_half_width;
        ([-a, -a, f64::NEG_INFINITY], [a, a, f64::INFINITY])
    }

    /// Input bounds.
    #[must_use]
    pub fn input_bounds(&self) -> ([f64; NU], [f64; NU]) {
        (
            [-self.max_speed, -self.max_turn_rate],
            [self.max_speed, self.max_turn_rate],
        )
    }
}

/// Sines and cosines of the heading at RK4's distinct stage points `ψ`, `ψ + hω/2`,
/// `ψ + hω` (computed as [`solver::discretize::rk4_step`] computes them).
struct StagePoints {
    c: [f64; 3],
    s: [f64; 3],
}

impl StagePoints {
    fn new(psi: f64, u: &[f64], dt_secs: f64) -> Self {
        let psi2 = psi + (0.5 * dt_secs) * u[1];
        let psi4 = psi + dt_secs * u[1];
        let (s1, c1) = (psi.sin(), psi.cos());
        let (s2, c2) = (psi2.sin(), psi2.cos());
        let (s4, c4) = (psi4.sin(), psi4.cos());
        Self {
            c: [c1, c2, c4],
            s: [s1, s2, s4],
        }
    }

    /// `C = cos ψ_1 + 4 cos ψ_2 + cos ψ_4`.
    fn sum_c(&self) -> f64 {
        self.c[0] + 4.0 * self.c[1] + self.c[2]
    }

    /// `S = sin ψ_1 + 4 sin ψ_2 + sin ψ_4`.
    fn sum_s(&self) -> f64 {
        self.s[0] + 4.0 * self.s[1] + self.s[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_turn_follows_a_circle() {
        // v = 0.5, ω = 1: a circle of radius 0.5; after π s the vehicle is at (0, 1) from (0,0,0).
        let m = Unicycle::default();
        let mut x = [0.0_f64; NX];
        let dt = 1e-3;
        for _ in 0..(std::f64::consts::PI / dt).round() as usize {
            let mut xn = [0.0; NX];
            m.step(&x, &[0.5, 1.0], dt, &mut xn);
            x = xn;
        }
        assert!(x[0].abs() < 1e-3 && (x[1] - 1.0).abs() < 1e-3, "{x:?}");
    }

    const POINTS: [([f64; NX], [f64; NU]); 4] = [
        ([0.3, -0.2, 0.7], [0.6, -1.3]),
        ([0.0, 0.0, 0.0], [0.0, 0.0]),
        ([-1.2, 0.9, -2.9], [-0.9, 1.9]),
        ([0.5, 1.4, 4.0], [1.0, 0.2]),
    ];

    #[test]
    fn closed_form_step_matches_rk4_and_dual_numbers() {
        use num_dual::DualSVec64;
        type D = DualSVec64<{ NX + NU }>;
        let m = Unicycle::default();
        for (x, u) in POINTS {
            for dt in [0.02, 0.1, 0.5] {
                let stride = NX + NU + 2;
                let mut jac = vec![f64::NAN; NX * stride];
                let mut xn = [0.0; NX];
                m.step_jacobian(&x, &u, dt, &mut xn, &mut jac, stride);
                let mut xn_ref = [0.0; NX];
                m.step(&x, &u, dt, &mut xn_ref);
                assert_eq!(xn.map(f64::to_bits), xn_ref.map(f64::to_bits), "value");
                let z: Vec<D> = x
                    .iter()
                    .chain(&u)
                    .enumerate()
                    .map(|(i, &v)| D::from_re(v).derivative(i))
                    .collect();
                let mut zn = [D::from_re(0.0); NX];
                m.step(&z[..NX], &z[NX..], dt, &mut zn);
                for (j, zj) in zn.iter().enumerate() {
                    let e = zj.eps.0.as_ref().map(|e| e.as_slice().to_vec());
                    let e = e.unwrap_or_else(|| vec![0.0; NX + NU]);
                    for c in 0..NX + NU {
                        let got = jac[j * stride + c];
                        assert!(
                            (got - e[c]).abs() <= 1e-14 * (1.0 + e[c].abs()),
                            "∂{j}/∂{c}: {got} vs {}",
                            e[c]
                        );
                    }
                    // Columns past the (x, u) block are untouched.
                    assert!(jac[j * stride + NX + NU].is_nan());
                }
            }
        }
    }

    #[test]
    fn closed_form_hessian_matches_second_order_dual_numbers() {
        use num_dual::Dual2SVec64;
        type D2 = Dual2SVec64<{ NX + NU }>;
        let m = Unicycle::default();
        let lambda = [0.7, -1.9, 3.1];
        for (x, u) in POINTS {
            for dt in [0.02, 0.1, 0.5] {
                let stride = NX + NU + 1;
                let mut hess = vec![0.25; (NX + NU) * stride];
                m.step_hessian(&x, &u, dt, &lambda, &mut hess, stride);
                let z: Vec<D2> = x
                    .iter()
                    .chain(&u)
                    .enumerate()
                    .map(|(i, &v)| D2::from_re(v).derivative(i))
                    .collect();
                let mut zn = [D2::from_re(0.0); NX];
                m.step(&z[..NX], &z[NX..], dt, &mut zn);
                let mut lag = D2::from_re(0.0);
                for (zj, l) in zn.iter().zip(lambda) {
                    lag += *zj * l;
                }
                let v2 = lag.v2.0.expect("second derivatives");
                for a in 0..NX + NU {
                    for b in 0..NX + NU {
                        let want = 0.25 + v2[(a, b)];
                        let got = hess[a * stride + b];
                        assert!(
                            (got - want).abs() <= 1e-13 * (1.0 + want.abs()),
                            "({a}, {b}): {got} vs {want}"
                        );
                    }
                    assert_eq!(
                        hess[a * stride + NX + NU].to_bits(),
                        0.25_f64.to_bits(),
                        "column past (x, u) untouched"
                    );
                }
            }
        }
    }
}
