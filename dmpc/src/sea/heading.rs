//! The platform's spatial job at sea: where the deck moves least. In a
//! homogeneous sea the deck's motion does not depend on where the vessel is, but on how it
//! lies to the waves: beam seas roll it, head seas pitch it. The heading map is the deck's
//! long-run quiescence index at the pad as a function of the vessel's heading `ψ`, at rest,
//!
//! ```text
//! f(ψ) = E[φ_tilt²] + c_z E[max(ż, 0)²]        (Deck::mean_index at heading ψ)
//! ```
//!
//! from the vessel's RAOs and the sea state (model knowledge, as a vessel has from its
//! seakeeping tables and a wave buoy). `f` is smooth and 2π-periodic, so it is kept as its
//! trigonometric interpolant of order `K` on `2K + 1` even headings,
//!
//! ```text
//! f̂(ψ) = a_0 + Σ_{k=1..K} (a_k cos kψ + b_k sin kψ)
//! ```
//!
//! which the platform's OCP evaluates for any scalar, so its gradient and Hessian in `ψ`
//! are exact. A record has no heading (it is the motion it is): no heading map.

use solver::Scalar;

use super::{Deck, SeaError, VesselPose};

/// The largest interpolation order.
pub const MAX_ORDER: usize = 64;

/// The order the trials use: 33 headings, 11° apart (interpolation error under 0.1 % of
/// the map's range for the default sea, `the_interpolant_matches_the_index_between_its_samples`).
pub const HEADING_MAP_ORDER: usize = 16;

/// The deck's long-run quiescence index against the vessel's heading ([`Self::fit`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingMap {
    /// `a_0..a_K`, rad².
    cos: Vec<f64>,
    /// `b_0 (= 0)..b_K`, rad².
    sin: Vec<f64>,
    /// The sampled `f` at the `2K + 1` headings `2πj/(2K + 1)`, rad².
    samples: Vec<f64>,
}

impl HeadingMap {
    /// The interpolant of order `order` of [`Deck::mean_index`] at rest at `position_m`,
    /// with the heave rate weighted by `heave_rate_weight`; `None` for a record.
    ///
    /// # Errors
    /// [`SeaError::Invalid`] for an order outside `1..=MAX_ORDER`.
    pub fn fit(
        deck: &Deck,
        position_m: [f64; 2],
        heave_rate_weight: f64,
        order: usize,
    ) -> Result<Option<Self>, SeaError> {
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(SeaError::Invalid(format!(
                "heading map: order {order} outside 1..={MAX_ORDER}"
            )));
        }
        if matches!(deck, Deck::Record { .. }) {
            return Ok(None);
        }
        let m = 2 * order + 1;
        let samples: Vec<f64> = (0..m)
            .map(|j| {
                let [x, y] = position_m;
                let pose = VesselPose::at_rest([x, y, std::f64::consts::TAU * j as f64 / m as f64]);
                deck.mean_index(&pose, heave_rate_weight)
            })
            .collect();
        Ok(Some(Self::interpolate(samples)))
    }

    /// The trigonometric interpolant of an odd number `2K + 1` of samples at the even
    /// headings `2πj/(2K + 1)`: `a_k = (2/M) Σ_j f_j cos kψ_j` (`a_0` with `1/M`), the
    /// same with `sin` for `b_k`; exact at the samples.
    fn interpolate(samples: Vec<f64>) -> Self {
        let m = samples.len();
        let order = (m - 1) / 2;
        let mut cos = vec![0.0; order + 1];
        let mut sin = vec![0.0; order + 1];
        for k in 0..=order {
            let scale = if k == 0 { 1.0 } else { 2.0 } / m as f64;
            for (j, f) in samples.iter().enumerate() {
                let angle = std::f64::consts::TAU * (k * j % m) as f64 / m as f64;
                cos[k] += scale * f * angle.cos();
                sin[k] += scale * f * angle.sin();
            }
        }
        sin[0] = 0.0;
        Self { cos, sin, samples }
    }

    /// `f̂(ψ)`, rad², for any scalar (the OCP's dual numbers carry its derivatives).
    pub fn value<T: Scalar>(&self, heading_rad: T) -> T {
        let mut v = T::from(self.cos[0]);
        for k in 1..self.cos.len() {
            let angle = heading_rad * k as f64;
            v = v + angle.cos() * self.cos[k] + angle.sin() * self.sin[k];
        }
        v
    }

    /// The smallest and largest sampled index, rad².
    #[must_use]
    pub fn range(&self) -> (f64, f64) {
        self.samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &f| {
                (lo.min(f), hi.max(f))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sea::SeaConfig;

    fn deck(hs: f64) -> Deck {
        let mut c = SeaConfig::default();
        c.state.significant_height_m = hs;
        Deck::build(&c, 7).unwrap()
    }

    #[test]
    fn the_interpolant_matches_the_index_between_its_samples() {
        let d = deck(0.2);
        let map = HeadingMap::fit(&d, [0.0, 0.0], 0.34, 16).unwrap().unwrap();
        let (lo, hi) = map.range();
        // Measured: 0.00488 .. 0.00726 rad² (rms 4.0° .. 4.9°) under cos² spreading.
        assert!(hi > 1.3 * lo, "the heading matters: {lo} .. {hi}");
        for i in 0..200 {
            let psi = std::f64::consts::TAU * (i as f64 + 0.37) / 200.0;
            let pose = VesselPose::at_rest([0.0, 0.0, psi]);
            let f = d.mean_index(&pose, 0.34);
            assert!(
                (map.value(psi) - f).abs() < 1e-3 * (hi - lo),
                "ψ = {psi}: {} vs {f}",
                map.value(psi)
            );
        }
    }

    #[test]
    fn its_derivatives_are_those_of_the_series() {
        use num_dual::Dual2_64;
        let map = HeadingMap::fit(&deck(0.2), [0.0, 0.0], 0.34, 12)
            .unwrap()
            .unwrap();
        for psi in [0.3, 1.9, 4.4] {
            let d = map.value(Dual2_64::from_re(psi).derivative());
            let h = 1e-4;
            let fd1 = (map.value(psi + h) - map.value(psi - h)) / (2.0 * h);
            let fd2 = (map.value(psi + h) - 2.0 * map.value(psi) + map.value(psi - h)) / (h * h);
            assert!(
                (d.v1 - fd1).abs() < 1e-6 * (1.0 + fd1.abs()),
                "{} {fd1}",
                d.v1
            );
            assert!(
                (d.v2 - fd2).abs() < 1e-4 * (1.0 + fd2.abs()),
                "{} {fd2}",
                d.v2
            );
        }
    }

    #[test]
    fn a_record_has_no_heading_map_and_a_bad_order_is_named() {
        let rec = crate::sea::DeckRecord::new(
            vec![0.0, 1.0],
            vec![0.0, 0.01],
            vec![0.0, 0.0],
            vec![0.0, 0.0],
        )
        .unwrap();
        let d = Deck::Record {
            record: rec,
            start_secs: 0.0,
        };
        assert!(HeadingMap::fit(&d, [0.0; 2], 0.34, 8).unwrap().is_none());
        let e = HeadingMap::fit(&deck(0.1), [0.0; 2], 0.34, 0).unwrap_err();
        assert!(e.to_string().contains("order"), "{e}");
    }
}
