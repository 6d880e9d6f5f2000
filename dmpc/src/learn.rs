//! Learning the tilt map (MODEL.md §4): the Experiment 3 data set and the GP fit.
//!
//! Data: `n` points by Latin hypercube over `qx, qy ∈ [−0.5, 0.5]`, `t_w ∈ [0, T_w)`, with
//! the pad's tilt measured with Gaussian noise on the angle (σ = 0.5° by default), the
//! target being the squared measured tilt in rad². Model: an SE kernel with ARD length
//! scales over `[qx, qy, t_w]` (paper eq. se), the time input wrapped modulo `T_w`,
//! the data mean as prior mean, hyperparameters by maximum marginal likelihood with
//! seeded restarts.

use gp::{
    Dataset, FitOutcome, FitSettings, GaussianProcess, GpError, HyperBound, InputPeriod, Kernel,
    PriorMean,
};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use crate::channel::standard_normal;
use crate::tilt::{TiltMap, WaveModel};

/// Where and how the Experiment 3 data are taken.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingPlan {
    /// Number of points.
    pub n: usize,
    /// Lower corner `[qx, qy]`, m.
    pub q_lo: [f64; 2],
    /// Upper corner, m.
    pub q_hi: [f64; 2],
    /// Noise on the measured tilt angle (standard deviation), deg.
    pub noise_deg: f64,
    /// Seed of the design and the noise.
    pub seed: u64,
}

impl Default for SamplingPlan {
    /// The paper's Experiment 3: 50 points over `[−0.5, 0.5]²`, 0.5° noise.
    fn default() -> Self {
        Self {
            n: 50,
            q_lo: [-0.5, -0.5],
            q_hi: [0.5, 0.5],
            noise_deg: 0.5,
            seed: 3,
        }
    }
}

/// Tilt samples `a = [qx, qy, t_w]` with targets `f_w` (rad²).
///
/// # Errors
/// [`GpError::Invalid`] for an empty plan or an inverted box.
pub fn sample_wave(wave: &WaveModel, plan: &SamplingPlan) -> Result<Dataset, GpError> {
    let period = wave.period_secs();
    let design = gp::latin_hypercube(
        plan.n,
        &[plan.q_lo[0], plan.q_lo[1], 0.0],
        &[plan.q_hi[0], plan.q_hi[1], period],
        plan.seed,
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed ^ 0x005e_ed0f_7117);
    let mut targets = Vec::with_capacity(plan.n);
    for a in design.chunks_exact(3) {
        let pitch = wave.pitch_deg(a[0], a[2]) + plan.noise_deg * standard_normal(&mut rng);
        targets.push(pitch.to_radians().powi(2));
    }
    Dataset::from_flat(3, design, targets)
}

/// Fits the tilt GP of MODEL.md §4 to `data` (time input wrapped with `period_secs`),
/// reporting each likelihood evaluation to `progress` ([`gp::fit_with_progress`]).
///
/// # Errors
/// Any error of the fit (e.g. non-finite data, more than [`gp::MAX_EXACT_POINTS`]
/// points).
pub fn fit_tilt_gp(
    data: Dataset,
    period_secs: f64,
    restarts: usize,
    seed: u64,
    progress: &mut dyn FnMut(gp::FitProgress),
) -> Result<FitOutcome, GpError> {
    let y = data.targets();
    let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
    let var = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len().max(1) as f64).max(1e-8);
    let builder = GaussianProcess::builder(Kernel::se_ard(var, &[0.5, 0.5, 0.3]), data)
        .noise_variance(1e-2 * var)
        .prior_mean(PriorMean::DataMean)
        .input_period(Some(InputPeriod {
            dim: 2,
            period: period_secs,
        }));
    let r = |lower: f64, upper: f64| HyperBound::Range { lower, upper };
    let settings = FitSettings {
        restarts,
        seed,
        // σ_η², ℓ_qx, ℓ_qy, ℓ_t, σ_ω².
        bounds: Some(vec![
            r(1e-3 * var, 1e2 * var),
            r(0.05, 20.0),
            r(0.05, 20.0),
            r(0.03, 10.0),
            r(1e-8, var),
        ]),
        ..FitSettings::default()
    };
    gp::fit_with_progress(builder, &settings, progress)
}

/// Root-mean-square error of the GP's mean against the wave on `n` fresh LHS points
/// of the plan's box (seed `seed`), rad².
///
/// # Errors
/// As [`gp::latin_hypercube`].
pub fn held_out_rmse(
    gp: &GaussianProcess,
    wave: &WaveModel,
    plan: &SamplingPlan,
    n: usize,
    seed: u64,
) -> Result<f64, GpError> {
    let design = gp::latin_hypercube(
        n,
        &[plan.q_lo[0], plan.q_lo[1], 0.0],
        &[plan.q_hi[0], plan.q_hi[1], wave.period_secs()],
        seed,
    )?;
    let mut ws = gp.workspace(&[])?;
    let mut sum = 0.0;
    for a in design.chunks_exact(3) {
        let truth = wave.eval([a[0], a[1]], a[2]).value;
        sum += (gp.mean(a, &mut ws)? - truth).powi(2);
    }
    Ok((sum / n.max(1) as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp3_data_and_fit_predict_the_wave() {
        let wave = WaveModel::harsh();
        let plan = SamplingPlan::default();
        let data = sample_wave(&wave, &plan).unwrap();
        assert_eq!(data.len(), 50);
        for (a, &y) in data.inputs().chunks_exact(3).zip(data.targets()) {
            assert!(a[0].abs() <= 0.5 && a[1].abs() <= 0.5 && (0.0..2.0).contains(&a[2]));
            // 0.5° noise on an angle of at most 8·4 = 32°; f_w ranges over [0, 0.27] rad².
            let truth = wave.tilt_rad(a[0], a[2]);
            assert!(
                (y.sqrt() - truth).abs() < 3f64.to_radians(),
                "{y} vs {truth}"
            );
        }
        let prior_mean = data.targets().iter().sum::<f64>() / data.len() as f64;
        let fit = fit_tilt_gp(data, 2.0, 3, 1, &mut |_| {}).unwrap();
        let rmse = held_out_rmse(&fit.gp, &wave, &plan, 200, 99).unwrap();
        // The reference: the same 200 held-out points, the standard deviation σ_f of
        // f_w over them, and the rmse of the constant predictor f̂ = ȳ (the training
        // targets' mean, the GP's prior mean), which is √(σ_f² + (ȳ − f̄)²) ≥ σ_f.
        let design =
            gp::latin_hypercube(200, &[-0.5, -0.5, 0.0], &[0.5, 0.5, wave.period_secs()], 99)
                .unwrap();
        let truth: Vec<f64> = design
            .chunks_exact(3)
            .map(|a| wave.eval([a[0], a[1]], a[2]).value)
            .collect();
        let n = truth.len() as f64;
        let f_bar = truth.iter().sum::<f64>() / n;
        let sigma_f = (truth.iter().map(|f| (f - f_bar).powi(2)).sum::<f64>() / n).sqrt();
        let rmse_mean = (truth.iter().map(|f| (f - prior_mean).powi(2)).sum::<f64>() / n).sqrt();
        eprintln!("held-out rmse {rmse:.4}, σ_f {sigma_f:.4}, mean predictor {rmse_mean:.4}");
        assert!(rmse_mean >= sigma_f);
        // Measured: rmse 0.0218 rad² = 0.24 σ_f (σ_f = 0.0919 rad²); the mean predictor
        // 0.0922 rad². The bound, 0.3 σ_f ≈ 0.028 rad², is near the 0.025 rad² that
        // gp/tests/harsh_map.rs asks of the same map; a constant predictor misses it by 3×.
        assert!(
            rmse < 0.3 * sigma_f,
            "held-out rmse {rmse} vs σ_f {sigma_f}"
        );
        assert!(rmse_mean > 0.3 * sigma_f);
    }
}
