//! The platform carrier as a small uncrewed surface vessel (MODEL.md §2.2's "welcome second
//! carrier"): Fossen's 3-DOF manoeuvring model in surge, sway and yaw.
//!
//! State `x = [x_n, y_n, ψ, u, v, r]` (position in the world frame, heading, body
//! velocities), input `τ = [X, N]` (surge force, N; yaw moment, N·m). There is no sway
//! force: the vessel is underactuated, like the unicycle.
//!
//! ```text
//! η̇ = R(ψ) ν,            R(ψ) = [cos ψ  −sin ψ  0;  sin ψ  cos ψ  0;  0  0  1]
//! M ν̇ + C(ν) ν + D(ν) ν = [X, 0, N]ᵀ
//! ```
//!
//! with `η = [x_n, y_n, ψ]`, `ν = [u, v, r]` and (Fossen 2011, *Handbook of Marine Craft
//! Hydrodynamics and Motion Control*, Wiley: the rigid-body kinetics of Ch. 3 restricted to
//! the horizontal plane, added mass and its Coriolis-centripetal matrix of Ch. 6, the
//! 3-DOF manoeuvring model of Ch. 7; the Coriolis matrices below are the book's
//! skew-symmetric parameterisation, `C(ν) = −C(ν)ᵀ`, which holds for `M = Mᵀ > 0`. We
//! cite chapters, not equation numbers: the book was not at hand to check them):
//!
//! ```text
//! M   = M_RB + M_A
//! M_RB = [m 0 0; 0 m m x_g; 0 m x_g I_z]            (y_g = 0: port-starboard symmetry)
//! M_A  = −[X_u̇ 0 0; 0 Y_v̇ Y_ṙ; 0 N_v̇ N_ṙ]         (N_v̇ = Y_ṙ, so M = Mᵀ > 0)
//! C_RB(ν) = [0 0 −m(x_g r + v); 0 0 m u; m(x_g r + v) −m u 0]
//! C_A(ν)  = [0 0 Y_v̇ v + Y_ṙ r; 0 0 −X_u̇ u; −Y_v̇ v − Y_ṙ r  X_u̇ u 0]
//! D(ν) ν  = −[X_u u + X_|u|u |u| u;  Y_v v + Y_r r;  N_v v + N_r r + N_|r|r |r| r]
//! ```
//!
//! `I_z` is the moment of inertia about the body origin's vertical axis (not the centre
//! of gravity's), and the hydrodynamic derivatives keep Fossen's signs (added masses and
//! damping derivatives are negative for a real hull).
//!
//! **Frames.** Fossen writes the model in NED (x north, y east, z down) with a body frame
//! x forward, y starboard, z down. Ours (MODEL.md §1) is x forward, y left, z up, in the world
//! and the body. The two are related by the rotation by π about x, in the world and in the
//! body: y and z change sign, and so do every lateral quantity (`y_n`, `v`, `Y`, `y_g`)
//! and every rotation about z (`ψ`, `r`, `N`). A proper rotation leaves the Newton-Euler
//! equations in the same form, and every coefficient above is a product of an even number
//! of sign-changing quantities (`Y_v̇ = ∂Y/∂v̇`, `N_ṙ`, `Y_ṙ`, `m x_g`, ...) except `y_g`,
//! which is zero. So the equations and the Otter's numbers carry over unchanged; only the
//! meaning changes: `ψ` is counter-clockwise about z up, east is `−y`, and a positive `N`
//! turns to port (the right propeller pushing harder).
//!
//! **Defaults: the Otter USV** (Maritime Robotics; L = 2.0 m, B = 1.08 m, hull 55 kg), as
//! modelled in Fossen's open-source Python Vehicle Simulator,
//! `src/python_vehicle_simulator/vehicles/otter.py` (github.com/cybergalactic/PythonVehicleSimulator),
//! reduced from its 6-DOF matrices to surge, sway and yaw by [`Usv::otter`], which says
//! which entries are kept and which are left out.

use solver::Scalar;
use solver::discretize::rk4_step_or_nan;

/// State dimension.
pub const NX: usize = 6;
/// Input dimension.
pub const NU: usize = 2;

/// A parameter of [`Usv`] that cannot describe a vessel; each variant names the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum UsvError {
    /// A parameter is NaN or infinite.
    #[error("usv: `{field}` is not finite")]
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A mass, inertia, limit or bound that must be positive is not.
    #[error("usv: `{field}` must be positive")]
    NonPositive {
        /// The field.
        field: &'static str,
    },
    /// `M = M_RB + M_A` is not symmetric (`N_v̇ ≠ Y_ṙ`), so `½ νᵀMν` is no kinetic energy.
    #[error("usv: `n_vdot_kg_m` must equal `y_rdot_kg_m` (M must be symmetric)")]
    MassMatrixAsymmetric,
    /// `M` is not positive definite; `field` names the failing pivot's parameter
    /// (`x_udot_kg` for surge, `y_vdot_kg` for sway, `iz_kg_m2` for the sway-yaw block).
    #[error("usv: the mass matrix is not positive definite (check `{field}`)")]
    MassMatrixNotPositiveDefinite {
        /// The field.
        field: &'static str,
    },
    /// A damping coefficient would feed energy in (`νᵀD(ν)ν < 0` for some ν).
    #[error("usv: `{field}` makes the damping non-dissipative")]
    NotDissipative {
        /// The field.
        field: &'static str,
    },
    /// The reverse surge force limit is not below zero and the forward one.
    #[error("usv: `min_surge_force_n` must be negative")]
    SurgeForceRange,
}

impl UsvError {
    /// The parameter the error names.
    #[must_use]
    pub fn field(&self) -> &'static str {
        match *self {
            Self::NonFinite { field }
            | Self::NonPositive { field }
            | Self::MassMatrixNotPositiveDefinite { field }
            | Self::NotDissipative { field } => field,
            Self::MassMatrixAsymmetric => "n_vdot_kg_m",
            Self::SurgeForceRange => "min_surge_force_n",
        }
    }
}

/// Parameters and limits of the 3-DOF surface vessel (units in the names; hydrodynamic
/// derivatives with Fossen's signs, see the module's equations).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Usv {
    /// Rigid-body mass `m`, kg (also the kinetic energy's mass).
    pub mass_kg: f64,
    /// Centre of gravity ahead of the body origin, `x_g`, m.
    pub x_g_m: f64,
    /// Moment of inertia about the body origin's z axis, `I_z`, kg·m².
    pub iz_kg_m2: f64,
    /// Surge added mass `X_u̇`, kg (negative).
    pub x_udot_kg: f64,
    /// Sway added mass `Y_v̇`, kg (negative).
    pub y_vdot_kg: f64,
    /// Sway-yaw added mass `Y_ṙ`, kg·m.
    pub y_rdot_kg_m: f64,
    /// Yaw-sway added mass `N_v̇`, kg·m (must equal `Y_ṙ`).
    pub n_vdot_kg_m: f64,
    /// Yaw added inertia `N_ṙ`, kg·m² (negative).
    pub n_rdot_kg_m2: f64,
    /// Linear surge damping `X_u`, kg/s (≤ 0).
    pub x_u_kg_per_s: f64,
    /// Quadratic surge damping `X_|u|u`, kg/m (≤ 0).
    pub x_uu_kg_per_m: f64,
    /// Linear sway damping `Y_v`, kg/s (≤ 0).
    pub y_v_kg_per_s: f64,
    /// Sway force from yaw rate `Y_r`, kg·m/s.
    pub y_r_kg_m_per_s: f64,
    /// Yaw moment from sway speed `N_v`, kg·m/s.
    pub n_v_kg_m_per_s: f64,
    /// Linear yaw damping `N_r`, kg·m²/s (≤ 0).
    pub n_r_kg_m2_per_s: f64,
    /// Quadratic yaw damping `N_|r|r`, kg·m² (≤ 0).
    pub n_rr_kg_m2: f64,
    /// Largest forward surge force `X`, N.
    pub max_surge_force_n: f64,
    /// Largest reverse surge force (negative), N.
    pub min_surge_force_n: f64,
    /// Yaw moment bound `|N|`, N·m.
    pub max_yaw_moment_nm: f64,
    /// Surge speed bound `|u|`, m/s.
    pub max_surge_speed_mps: f64,
    /// Sway speed bound `|v|`, m/s.
    pub max_sway_speed_mps: f64,
    /// Yaw-rate bound `|r|`, rad/s.
    pub max_yaw_rate_radps: f64,
    /// Arena half-width: `|x_n|, |y_n|` ≤ this, m.
    pub arena_half_width_m: f64,
}

impl Default for Usv {
    /// [`Usv::otter`].
    fn default() -> Self {
        Self::otter()
    }
}

/// The Otter's data as `otter.py` states it (hull, payload, geometry, propellers).
mod otter {
    /// Standard gravity there, m/s².
    pub const G: f64 = 9.81;
    /// Hull mass, kg.
    pub const HULL_KG: f64 = 55.0;
    /// Payload mass, kg, and its longitudinal position, m.
    pub const PAYLOAD_KG: f64 = 25.0;
    pub const PAYLOAD_X_M: f64 = 0.05;
    /// The hull's centre of gravity ahead of the origin, m.
    pub const HULL_XG_M: f64 = 0.2;
    /// Length, m; the yaw radius of gyration is `0.25 L`.
    pub const LENGTH_M: f64 = 2.0;
    /// Maximum forward speed, 6 knots, m/s.
    pub const U_MAX_MPS: f64 = 6.0 * 0.5144;
    /// Time constants of sway and yaw, s.
    pub const T_SWAY_SECS: f64 = 1.0;
    pub const T_YAW_SECS: f64 = 1.0;
    /// Bollard pull of the two propellers together, forward and reverse, kgf.
    pub const BOLLARD_FWD_KGF: f64 = 24.4;
    pub const BOLLARD_REV_KGF: f64 = 13.6;
    /// Lateral distance of each propeller from the centre line, m.
    pub const PROP_Y_M: f64 = 0.395;
}

impl Usv {
    /// Fossen's Otter USV reduced to 3 DOF (source: `otter.py` of the Python Vehicle
    /// Simulator; Fossen 2021, the Handbook's 2nd edition, which it cites).
    ///
    /// `otter.py` builds 6-DOF matrices over `[u, v, w, p, q, r]` for the hull (55 kg,
    /// CG at x = 0.2 m) carrying a 25 kg payload at x = 0.05 m, so `m = 80 kg` and
    /// `x_g = (55·0.2 + 25·0.05)/80 = 0.153 m`. Kept: the rows and columns of u, v, r of
    /// its `M = M_RB + M_A` and `D`, its quadratic yaw damping and its propeller limits.
    /// Left out: heave, roll and pitch with the entries that couple them to the plane
    /// (`m z_g` in `M_RB`, the restoring matrix `G`, the payload's weight `g_0`), the
    /// cross-flow drag strip integral in sway and yaw, ocean currents, and the
    /// propellers' first-order lag (`T_n = 0.1 s`): the input is the force and moment.
    ///
    /// ```text
    /// I_g,z = 55 (0.25 L)² + 55 x_g² + 25 · 0.05²        (otter.py's Ig[2,2], about CG)
    /// I_z   = I_g,z + m x_g²                              (M_RB[5,5] after H(r_g))
    /// X_u̇ = −0.1 · 55,  Y_v̇ = −1.5 · 55,  N_ṙ = −1.7 I_g,z,  Y_ṙ = N_v̇ = 0
    /// X_u = −24.4 g / U_max   (the forward bollard pull balances linear drag at U_max)
    /// Y_v = −M_22 / T_sway,   N_r = −M_33 / T_yaw,   N_|r|r = 10 N_r,   X_|u|u = 0
    /// ```
    ///
    /// giving `M = [85.5 0 0; 0 162.5 12.25; 0 12.25 42.65]`, `X_u = −77.55 kg/s`,
    /// `Y_v = −162.5 kg/s`, `N_r = −42.65`, `N_|r|r = −426.5`.
    ///
    /// Input limits from the propellers: each gives a thrust in `[T⁻, T⁺]` with
    /// `T⁺ = ½ · 24.4 g = 119.7 N` and `T⁻ = −½ · 13.6 g = −66.7 N` (otter.py's
    /// `n_max`, `n_min` through its bollard coefficients), and `X = T_1 + T_2`,
    /// `N = y_p (T_right − T_left)`, `y_p = 0.395 m`. The reachable `(X, N)` is a
    /// parallelogram; the box `X ∈ [2T⁻ + d, 2T⁺ − d]`, `|N| ≤ y_p d` lies inside it for
    /// any `0 ≤ d ≤ T⁺ − T⁻`, and `d = (T⁺ − T⁻)/2` gives the largest such box:
    /// `X ∈ [−40.2, 146.2] N`, `|N| ≤ 36.8 N·m` (our choice of box).
    ///
    /// Speed bounds: `|u| ≤ U_max = 3.09 m/s` (otter.py), `|v| ≤ 1 m/s` and
    /// `|r| ≤ 1 rad/s` (our choice, far above what the inputs reach in the arena); arena
    /// `±1.5 m` as the unicycle's.
    #[must_use]
    pub fn otter() -> Self {
        use otter::*;
        let m = HULL_KG + PAYLOAD_KG;
        let x_g = (HULL_KG * HULL_XG_M + PAYLOAD_KG * PAYLOAD_X_M) / m;
        let r66 = 0.25 * LENGTH_M;
        let ig_z = HULL_KG * r66 * r66 + HULL_KG * x_g * x_g + PAYLOAD_KG * PAYLOAD_X_M.powi(2);
        let iz = ig_z + m * x_g * x_g;
        let (x_udot, y_vdot, n_rdot) = (-0.1 * HULL_KG, -1.5 * HULL_KG, -1.7 * ig_z);
        let m22 = m - y_vdot;
        let m33 = iz - n_rdot;
        let n_r = -m33 / T_YAW_SECS;
        let t_fwd = 0.5 * BOLLARD_FWD_KGF * G;
        let t_rev = -0.5 * BOLLARD_REV_KGF * G;
        let d = 0.5 * (t_fwd - t_rev);
        Self {
            mass_kg: m,
            x_g_m: x_g,
            iz_kg_m2: iz,
            x_udot_kg: x_udot,
            y_vdot_kg: y_vdot,
            y_rdot_kg_m: 0.0,
            n_vdot_kg_m: 0.0,
            n_rdot_kg_m2: n_rdot,
            x_u_kg_per_s: -BOLLARD_FWD_KGF * G / U_MAX_MPS,
            x_uu_kg_per_m: 0.0,
            y_v_kg_per_s: -m22 / T_SWAY_SECS,
            y_r_kg_m_per_s: 0.0,
            n_v_kg_m_per_s: 0.0,
            n_r_kg_m2_per_s: n_r,
            n_rr_kg_m2: 10.0 * n_r,
            max_surge_force_n: 2.0 * t_fwd - d,
            min_surge_force_n: 2.0 * t_rev + d,
            max_yaw_moment_nm: PROP_Y_M * d,
            max_surge_speed_mps: U_MAX_MPS,
            max_sway_speed_mps: 1.0,
            max_yaw_rate_radps: 1.0,
            arena_half_width_m: 1.5,
        }
    }

    /// The mass matrix `M = M_RB + M_A` (row-major 3×3 over `[u, v, r]`).
    #[must_use]
    pub fn mass_matrix(&self) -> [[f64; 3]; 3] {
        let mxg = self.mass_kg * self.x_g_m;
        [
            [self.mass_kg - self.x_udot_kg, 0.0, 0.0],
            [0.0, self.mass_kg - self.y_vdot_kg, mxg - self.y_rdot_kg_m],
            [
                0.0,
                mxg - self.n_vdot_kg_m,
                self.iz_kg_m2 - self.n_rdot_kg_m2,
            ],
        ]
    }

    /// Checks every parameter: finite; mass, inertia, limits and bounds positive;
    /// `M` symmetric positive definite; damping dissipative (`X_u, X_|u|u, Y_v, N_r,
    /// N_|r|r ≤ 0` and `−[Y_v ½(Y_r+N_v); ½(Y_r+N_v) N_r]` positive semidefinite);
    /// `min_surge_force_n < 0`.
    ///
    /// # Errors
    /// The first [`UsvError`] found, naming its field.
    pub fn validate(&self) -> Result<(), UsvError> {
        for (field, v) in self.fields() {
            if !v.is_finite() {
                return Err(UsvError::NonFinite { field });
            }
        }
        for (field, v) in [
            ("mass_kg", self.mass_kg),
            ("iz_kg_m2", self.iz_kg_m2),
            ("max_surge_force_n", self.max_surge_force_n),
            ("max_yaw_moment_nm", self.max_yaw_moment_nm),
            ("max_surge_speed_mps", self.max_surge_speed_mps),
            ("max_sway_speed_mps", self.max_sway_speed_mps),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("arena_half_width_m", self.arena_half_width_m),
        ] {
            if v <= 0.0 {
                return Err(UsvError::NonPositive { field });
            }
        }
        if self.min_surge_force_n >= 0.0 {
            return Err(UsvError::SurgeForceRange);
        }
        let scale = self.mass_kg.max(self.iz_kg_m2);
        if (self.n_vdot_kg_m - self.y_rdot_kg_m).abs() > 1e-12 * scale {
            return Err(UsvError::MassMatrixAsymmetric);
        }
        let mm = self.mass_matrix();
        let pivots = [
            ("x_udot_kg", mm[0][0]),
            ("y_vdot_kg", mm[1][1]),
            ("iz_kg_m2", mm[1][1] * mm[2][2] - mm[1][2] * mm[2][1]),
        ];
        for (field, p) in pivots {
            if p <= 0.0 {
                return Err(UsvError::MassMatrixNotPositiveDefinite { field });
            }
        }
        for (field, v) in [
            ("x_u_kg_per_s", self.x_u_kg_per_s),
            ("x_uu_kg_per_m", self.x_uu_kg_per_m),
            ("y_v_kg_per_s", self.y_v_kg_per_s),
            ("n_r_kg_m2_per_s", self.n_r_kg_m2_per_s),
            ("n_rr_kg_m2", self.n_rr_kg_m2),
        ] {
            if v > 0.0 {
                return Err(UsvError::NotDissipative { field });
            }
        }
        let off = 0.5 * (self.y_r_kg_m_per_s + self.n_v_kg_m_per_s);
        if self.y_v_kg_per_s * self.n_r_kg_m2_per_s < off * off {
            return Err(UsvError::NotDissipative {
                field: "y_r_kg_m_per_s",
            });
        }
        Ok(())
    }

    fn fields(&self) -> [(&'static str, f64); 22] {
        [
            ("mass_kg", self.mass_kg),
            ("x_g_m", self.x_g_m),
            ("iz_kg_m2", self.iz_kg_m2),
            ("x_udot_kg", self.x_udot_kg),
            ("y_vdot_kg", self.y_vdot_kg),
            ("y_rdot_kg_m", self.y_rdot_kg_m),
            ("n_vdot_kg_m", self.n_vdot_kg_m),
            ("n_rdot_kg_m2", self.n_rdot_kg_m2),
            ("x_u_kg_per_s", self.x_u_kg_per_s),
            ("x_uu_kg_per_m", self.x_uu_kg_per_m),
            ("y_v_kg_per_s", self.y_v_kg_per_s),
            ("y_r_kg_m_per_s", self.y_r_kg_m_per_s),
            ("n_v_kg_m_per_s", self.n_v_kg_m_per_s),
            ("n_r_kg_m2_per_s", self.n_r_kg_m2_per_s),
            ("n_rr_kg_m2", self.n_rr_kg_m2),
            ("max_surge_force_n", self.max_surge_force_n),
            ("min_surge_force_n", self.min_surge_force_n),
            ("max_yaw_moment_nm", self.max_yaw_moment_nm),
            ("max_surge_speed_mps", self.max_surge_speed_mps),
            ("max_sway_speed_mps", self.max_sway_speed_mps),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("arena_half_width_m", self.arena_half_width_m),
        ]
    }

    /// Continuous dynamics: `η̇ = R(ψ) ν` and `ν̇ = M⁻¹ (τ − C(ν)ν − D(ν)ν)` with
    /// `τ = [X, 0, N]` (the module's equations). `M`'s surge row is decoupled
    /// (`y_g = 0`), so the inverse is a division and a 2×2 solve.
    pub fn xdot<T: Scalar>(&self, x: &[T], tau: &[T], xdot: &mut [T]) {
        let (psi, u, v, r) = (x[2], x[3], x[4], x[5]);
        let (s, c) = (psi.sin(), psi.cos());
        xdot[0] = u * c - v * s;
        xdot[1] = u * s + v * c;
        xdot[2] = r;

        let m = self.mass_kg;
        let mxg = m * self.x_g_m;
        // C(ν)ν = C_RB(ν)ν + C_A(ν)ν; a_u = X_u̇ u, a_v = Y_v̇ v + Y_ṙ r.
        let a_u = u * self.x_udot_kg;
        let a_v = v * self.y_vdot_kg + r * self.y_rdot_kg_m;
        let c1 = -(v * m + r * mxg) * r + a_v * r;
        let c2 = u * r * m - a_u * r;
        let c3 = (v * m + r * mxg) * u - u * v * m - a_v * u + a_u * v;
        // D(ν)ν.
        let d1 = -(u * self.x_u_kg_per_s + abs_times(u) * self.x_uu_kg_per_m);
        let d2 = -(v * self.y_v_kg_per_s + r * self.y_r_kg_m_per_s);
        let d3 =
            -(v * self.n_v_kg_m_per_s + r * self.n_r_kg_m2_per_s + abs_times(r) * self.n_rr_kg_m2);
        let f1 = tau[0] - c1 - d1;
        let f2 = -c2 - d2;
        let f3 = tau[1] - c3 - d3;

        let mm = self.mass_matrix();
        let det = mm[1][1] * mm[2][2] - mm[1][2] * mm[2][1];
        xdot[3] = f1 / mm[0][0];
        xdot[4] = (f2 * mm[2][2] - f3 * mm[1][2]) / det;
        xdot[5] = (f3 * mm[1][1] - f2 * mm[2][1]) / det;
    }

    /// One RK4 step with the input held.
    pub fn step<T: Scalar>(&self, x: &[T], tau: &[T], dt_secs: f64, x_next: &mut [T]) {
        rk4_step_or_nan::<T, NX>(x, dt_secs, |x, xd| self.xdot(x, tau, xd), x_next);
    }

    /// Kinetic energy `½ νᵀ M ν` (rigid body and added mass), J.
    #[must_use]
    pub fn kinetic_energy_j(&self, x: &[f64]) -> f64 {
        let mm = self.mass_matrix();
        let nu = [x[3], x[4], x[5]];
        let mut e = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                e += nu[i] * mm[i][j] * nu[j];
            }
        }
        0.5 * e
    }

    /// State bounds: the arena in position, heading free, the speed bounds on `u, v, r`.
    #[must_use]
    pub fn state_bounds(&self) -> ([f64; NX], [f64; NX]) {
        let a = self.arena_half_width_m;
        let (u, v, r) = (
            self.max_surge_speed_mps,
            self.max_sway_speed_mps,
            self.max_yaw_rate_radps,
        );
        (
            [-a, -a, f64::NEG_INFINITY, -u, -v, -r],
            [a, a, f64::INFINITY, u, v, r],
        )
    }

    /// Input bounds: `X ∈ [min_surge_force_n, max_surge_force_n]`, `|N| ≤ max_yaw_moment_nm`.
    #[must_use]
    pub fn input_bounds(&self) -> ([f64; NU], [f64; NU]) {
        (
            [self.min_surge_force_n, -self.max_yaw_moment_nm],
            [self.max_surge_force_n, self.max_yaw_moment_nm],
        )
    }
}

/// `|a| a`, written by branch so that dual numbers get its derivative `2|a|` exactly.
fn abs_times<T: Scalar>(a: T) -> T {
    if a.re() >= 0.0 { a * a } else { -(a * a) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use solver::discretize::rk4_step;

    type Mat = [[f64; 3]; 3];

    /// A vessel with every term switched on (cross terms, quadratic surge), still valid.
    fn full() -> Usv {
        Usv {
            y_rdot_kg_m: -3.0,
            n_vdot_kg_m: -3.0,
            x_uu_kg_per_m: -20.0,
            y_r_kg_m_per_s: -4.0,
            n_v_kg_m_per_s: 2.0,
            ..Usv::otter()
        }
    }

    /// The book's matrices, written out entry by entry, independent of `xdot`.
    fn matrices(p: &Usv, nu: [f64; 3]) -> (Mat, Mat, Mat) {
        let [u, v, r] = nu;
        let (m, xg) = (p.mass_kg, p.x_g_m);
        let m_rb = [[m, 0.0, 0.0], [0.0, m, m * xg], [0.0, m * xg, p.iz_kg_m2]];
        let m_a = [
            [-p.x_udot_kg, 0.0, 0.0],
            [0.0, -p.y_vdot_kg, -p.y_rdot_kg_m],
            [0.0, -p.n_vdot_kg_m, -p.n_rdot_kg_m2],
        ];
        let c_rb = [
            [0.0, 0.0, -m * (xg * r + v)],
            [0.0, 0.0, m * u],
            [m * (xg * r + v), -m * u, 0.0],
        ];
        let a = p.y_vdot_kg * v + p.y_rdot_kg_m * r;
        let b = p.x_udot_kg * u;
        let c_a = [[0.0, 0.0, a], [0.0, 0.0, -b], [-a, b, 0.0]];
        let d = [
            [-p.x_u_kg_per_s - p.x_uu_kg_per_m * u.abs(), 0.0, 0.0],
            [0.0, -p.y_v_kg_per_s, -p.y_r_kg_m_per_s],
            [
                0.0,
                -p.n_v_kg_m_per_s,
                -p.n_r_kg_m2_per_s - p.n_rr_kg_m2 * r.abs(),
            ],
        ];
        let add = |x: Mat, y: Mat| {
            let mut s = x;
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] += y[i][j];
                }
            }
            s
        };
        (add(m_rb, m_a), add(c_rb, c_a), d)
    }

    fn mul(a: &Mat, x: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2])
    }

    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    #[test]
    fn otter_defaults_are_the_source_numbers_and_valid() {
        let p = Usv::otter();
        p.validate().expect("otter is valid");
        assert_eq!(p, Usv::default());
        let mm = p.mass_matrix();
        let want = [[85.5, 0.0, 0.0], [0.0, 162.5, 12.25], [0.0, 12.25, 42.6515]];
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (mm[i][j] - want[i][j]).abs() < 1e-4,
                    "M[{i}][{j}] = {}",
                    mm[i][j]
                );
            }
        }
        assert!((p.mass_kg - 80.0).abs() < 1e-12);
        assert!((p.x_u_kg_per_s + 77.554).abs() < 1e-3);
        assert!((p.n_rr_kg_m2 + 426.515).abs() < 1e-3);
        assert!((p.max_surge_force_n - 146.169).abs() < 1e-3);
        assert!((p.min_surge_force_n + 40.221).abs() < 1e-3);
        assert!((p.max_yaw_moment_nm - 36.812).abs() < 1e-3);
    }

    #[test]
    fn input_box_corners_are_reachable_by_the_two_propellers() {
        // Allocation X = T_l + T_r, N = y_p (T_r − T_l), each T in [−½·13.6 g, ½·24.4 g].
        let p = Usv::otter();
        let (lo, hi) = p.input_bounds();
        let (t_min, t_max, y_p) = (-0.5 * 13.6 * 9.81, 0.5 * 24.4 * 9.81, 0.395);
        for x in [lo[0], hi[0]] {
            for n in [lo[1], hi[1]] {
                let t_r = 0.5 * (x + n / y_p);
                let t_l = 0.5 * (x - n / y_p);
                for t in [t_r, t_l] {
                    assert!(t >= t_min - 1e-9 && t <= t_max + 1e-9, "({x}, {n}): {t}");
                }
            }
        }
    }

    #[test]
    fn xdot_satisfies_the_equations_of_motion() {
        // M ν̇ + C(ν)ν + D(ν)ν = [X, 0, N] and η̇ = R(ψ)ν with separately written matrices.
        let mut rng = test_support::Lcg64(7);
        for p in [Usv::otter(), full()] {
            for _ in 0..200 {
                let x = [0.3, -0.4, rng.range(-4.0, 4.0)]
                    .into_iter()
                    .chain([0; 3].map(|_| rng.range(-2.0, 2.0)))
                    .collect::<Vec<_>>();
                let tau = [rng.range(-150.0, 150.0), rng.range(-40.0, 40.0)];
                let mut xd = [0.0; NX];
                p.xdot(&x, &tau, &mut xd);
                let nu = [x[3], x[4], x[5]];
                let (m, c, d) = matrices(&p, nu);
                let (mnd, cn, dn) = (mul(&m, [xd[3], xd[4], xd[5]]), mul(&c, nu), mul(&d, nu));
                let want = [tau[0], 0.0, tau[1]];
                for i in 0..3 {
                    let lhs = mnd[i] + cn[i] + dn[i];
                    assert!(
                        (lhs - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                        "row {i}"
                    );
                }
                let (s, co) = x[2].sin_cos();
                assert!((xd[0] - (co * nu[0] - s * nu[1])).abs() < 1e-12);
                assert!((xd[1] - (s * nu[0] + co * nu[1])).abs() < 1e-12);
                assert!((xd[2] - nu[2]).abs() < 1e-15);
                // And the book's C is skew-symmetric: νᵀCν = 0.
                assert!(dot(nu, cn).abs() < 1e-9 * (1.0 + dot(nu, mul(&m, nu))));
            }
        }
    }

    #[test]
    fn kinetic_energy_changes_by_input_power_minus_dissipation() {
        // d/dt ½νᵀMν = νᵀτ − νᵀD(ν)ν along any trajectory, because C(ν) is skew:
        // integrate the right-hand side beside the state and compare.
        for p in [Usv::otter(), full()] {
            let mut z = [0.0, 0.0, 0.3, 0.8, -0.3, 0.4, 0.0];
            let e0 = p.kinetic_energy_j(&z[..NX]);
            let dt = 2e-3;
            for k in 0..3000 {
                let t = k as f64 * dt;
                let tau = [60.0 * (0.7 * t).sin() + 20.0, 25.0 * (1.3 * t).cos()];
                let mut zn = [0.0; NX + 1];
                rk4_step(
                    &z,
                    dt,
                    |z, zd| {
                        p.xdot(&z[..NX], &tau, &mut zd[..NX]);
                        let nu = [z[3], z[4], z[5]];
                        let (_, _, d) = matrices(&p, nu);
                        zd[NX] = nu[0] * tau[0] + nu[2] * tau[1] - dot(nu, mul(&d, nu));
                    },
                    &mut zn,
                );
                z = zn;
            }
            let de = p.kinetic_energy_j(&z[..NX]) - e0;
            assert!(z[NX].abs() > 1.0, "the test moves energy: {}", z[NX]);
            assert!(
                (de - z[NX]).abs() < 1e-7 * (1.0 + de.abs()),
                "{de} vs {}",
                z[NX]
            );
        }
    }

    #[test]
    fn steady_surge_speed_is_the_root_of_the_surge_damping() {
        // Constant X from rest: v = r = 0 stay zero and u → the positive root of
        // −X_u u − X_|u|u u² = X.
        for (p, x_force) in [(Usv::otter(), 100.0_f64), (full(), 100.0), (full(), -30.0)] {
            let mut x = [0.0_f64; NX];
            for _ in 0..30_000 {
                let mut xn = [0.0; NX];
                p.step(&x, &[x_force, 0.0], 1e-3, &mut xn);
                x = xn;
            }
            let (d1, d2) = (-p.x_u_kg_per_s, -p.x_uu_kg_per_m);
            let a = x_force.abs();
            let u_abs = if d2 == 0.0 {
                a / d1
            } else {
                (-d1 + (d1 * d1 + 4.0 * d2 * a).sqrt()) / (2.0 * d2)
            };
            let want = u_abs * x_force.signum();
            assert!((x[3] - want).abs() < 1e-9, "{} vs {want}", x[3]);
            assert!(x[4].abs() < 1e-12 && x[5].abs() < 1e-12 && x[1].abs() < 1e-12);
            assert!((x[0] - 30.0 * want).abs() < 0.1 * want.abs() * 30.0);
        }
    }

    #[test]
    fn rk4_step_dual_derivatives_match_finite_differences() {
        use num_dual::DualSVec64;
        type D = DualSVec64<{ NX + NU }>;
        let mut rng = test_support::Lcg64(3);
        for p in [Usv::otter(), full()] {
            for _ in 0..20 {
                let z: Vec<f64> = (0..NX + NU)
                    .map(|i| match i {
                        0..=2 => rng.range(-1.5, 1.5),
                        3..=5 => rng.range(-1.0, 1.0),
                        _ => rng.range(-40.0, 40.0),
                    })
                    .collect();
                let dt = 0.1;
                let fd = solver::fd::jacobian(|z, out| p.step(&z[..NX], &z[NX..], dt, out), &z, NX);
                let zd: Vec<D> = z
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| D::from_re(v).derivative(i))
                    .collect();
                let mut xn = [D::from_re(0.0); NX];
                p.step(&zd[..NX], &zd[NX..], dt, &mut xn);
                for (j, xj) in xn.iter().enumerate() {
                    let e = xj.eps.0.as_ref().map(|e| e.as_slice().to_vec());
                    let e = e.unwrap_or_else(|| vec![0.0; NX + NU]);
                    for c in 0..NX + NU {
                        let want = fd[j * (NX + NU) + c];
                        assert!(
                            (e[c] - want).abs() <= 1e-6 * (1.0 + want.abs()),
                            "∂{j}/∂{c}: {} vs {want}",
                            e[c]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn bad_parameters_name_their_field() {
        let ok = Usv::otter();
        let cases: [(Usv, UsvError); 8] = [
            (
                Usv {
                    mass_kg: f64::NAN,
                    ..ok.clone()
                },
                UsvError::NonFinite { field: "mass_kg" },
            ),
            (
                Usv {
                    n_rr_kg_m2: f64::INFINITY,
                    ..ok.clone()
                },
                UsvError::NonFinite {
                    field: "n_rr_kg_m2",
                },
            ),
            (
                Usv {
                    mass_kg: 0.0,
                    ..ok.clone()
                },
                UsvError::NonPositive { field: "mass_kg" },
            ),
            (
                Usv {
                    max_yaw_moment_nm: -1.0,
                    ..ok.clone()
                },
                UsvError::NonPositive {
                    field: "max_yaw_moment_nm",
                },
            ),
            (
                Usv {
                    // I_z below m x_g² + ...: the sway-yaw block is indefinite.
                    iz_kg_m2: 0.1,
                    n_rdot_kg_m2: 0.0,
                    ..ok.clone()
                },
                UsvError::MassMatrixNotPositiveDefinite { field: "iz_kg_m2" },
            ),
            (
                Usv {
                    n_vdot_kg_m: 1.0,
                    ..ok.clone()
                },
                UsvError::MassMatrixAsymmetric,
            ),
            (
                Usv {
                    x_u_kg_per_s: 5.0,
                    ..ok.clone()
                },
                UsvError::NotDissipative {
                    field: "x_u_kg_per_s",
                },
            ),
            (
                Usv {
                    min_surge_force_n: 10.0,
                    ..ok.clone()
                },
                UsvError::SurgeForceRange,
            ),
        ];
        for (p, want) in cases {
            assert_eq!(p.validate(), Err(want));
            assert!(want.to_string().starts_with("usv: "));
        }
        let e = serde_json::from_str::<Usv>(r#"{"mass": 3.0}"#).expect_err("unknown field");
        assert!(e.to_string().contains("mass"), "{e}");
        let p: Usv = serde_json::from_str(r#"{"mass_kg": 60.0}"#).expect("partial");
        assert!((p.mass_kg - 60.0).abs() < 1e-12 && (p.iz_kg_m2 - ok.iz_kg_m2).abs() < 1e-12);
    }
}
