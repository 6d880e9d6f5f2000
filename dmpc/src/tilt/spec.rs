//! The description of a tilt map (the `map` of an OCP instance file, MODEL.md §10): which map,
//! with the numbers that rebuild it. Data only, beneath the maps and the instance format
//! ([`crate::instance`] rebuilds a map from it).

use serde::{Deserialize, Serialize};

/// The tilt map of an instance (MODEL.md §3, §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum MapSpec {
    /// The prescribed wave `θ = A (qx + b) sin(π (T0 + t + qx))` deg, `f_w = (πθ/180)²`.
    Oracle {
        /// A, deg/m.
        amplitude_deg: f64,
        /// b, m.
        offset_m: f64,
        /// T0, s.
        phase_secs: f64,
        /// T_w, s (2 for this wave).
        period_secs: f64,
    },
    /// A GP over `[qx, qy, t_w]`: its model file (MODEL.md §4) and the jitter its Cholesky
    /// factorisation needed (0 if none).
    Gp {
        /// The GP model file.
        model: gp::ModelFile,
        /// Absolute jitter on the diagonal of `K` (informational: rebuilding finds it
        /// again).
        jitter: f64,
        /// T_w, s, the period the phases of the platform's map term span.
        period_secs: f64,
    },
}
