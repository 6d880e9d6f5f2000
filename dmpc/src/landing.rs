//! The landing function of MODEL.md §5 (paper eq. land_fcn): with the goal's height above the
//! deck `e = g^m_z − z_d` and the holding height `h_d`,
//!
//! ```text
//! h(e) = 1 / (1 + exp((e − h_d) / 0.15))     if e ≥ 0.16
//! h(e) = 1 / (1 + exp(−(e − h_d) / 0.01))    otherwise
//! ```
//!
//! With the default `h_d = 0.16` both branches meet at 0.5, so `h` is continuous (its
//! slope jumps from −1/0.04 to −1/0.6 at the switch). Written once for every scalar, so the
//! tilt term `λ_u Σ h(e_g) μ` gets exact derivatives inside the multirotor's OCP.

use solver::Scalar;

/// Height above the deck at which the two branches switch, m.
pub const BRANCH_SWITCH_M: f64 = 0.16;

/// `h(e)` for holding height `h_d` (m).
pub fn landing_function<T: Scalar>(e: T, holding_height_m: f64) -> T {
    let one = T::one();
    if e.re() >= BRANCH_SWITCH_M {
        one / (one + ((e - holding_height_m) / 0.15).exp())
    } else {
        one / (one + (-(e - holding_height_m) / 0.01).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual2_64;

    #[test]
    fn continuous_at_the_switch_with_the_default_holding_height() {
        let below = landing_function(BRANCH_SWITCH_M - 1e-12, 0.16);
        let above = landing_function(BRANCH_SWITCH_M, 0.16);
        assert!((below - 0.5).abs() < 1e-9 && (above - 0.5).abs() < 1e-15);
        // The authors' 0.3 m holding height makes h jump at the switch (MODEL.md §5).
        let jump = landing_function(0.16, 0.3) - landing_function(0.16 - 1e-9, 0.3);
        assert!(jump > 0.7, "{jump}");
    }

    #[test]
    fn vanishes_below_and_saturates_above() {
        assert!(landing_function(0.0, 0.16) < 1e-6);
        assert!(landing_function(1.0, 0.16) < 0.01);
        assert!(landing_function(0.17, 0.16) > 0.48);
    }

    #[test]
    fn dual_derivatives_match_the_formula() {
        for e in [0.05, 0.155, 0.2, 0.5] {
            let d = landing_function(Dual2_64::from_re(e).derivative(), 0.16);
            let scale = if e >= BRANCH_SWITCH_M { 0.15 } else { -0.01 };
            let h = landing_function(e, 0.16);
            // h = σ(−(e − h_d)/s) ⇒ h' = −h(1 − h)/s.
            let expected = -h * (1.0 - h) / scale;
            assert!(
                (d.v1 - expected).abs() < 1e-9 * (1.0 + expected.abs()),
                "{e}: {} vs {expected}",
                d.v1
            );
            assert!((d.re - h).abs() < 1e-15);
        }
    }
}
