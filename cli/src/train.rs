//! `dmpc-cli train-gp`: the Experiment 3 data set (or recorded samples from CSV), the
//! GP fit, and its model file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use dmpc::learn::{SamplingPlan, fit_tilt_gp, held_out_rmse, sample_wave};
use dmpc::tilt::{TiltMap, WaveModel};
use gp::{Dataset, GaussianProcess};

use crate::run::WaveArg;

/// Arguments of `train-gp`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Where to write the model file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// The wave sampled for the synthetic data set (and the reference of the held-out
    /// error).
    #[arg(long, value_enum, default_value = "harsh")]
    pub wave: WaveArg,
    /// Recorded samples instead of the synthetic set: CSV with the header
    /// `qx,qy,t_wave,tilt_deg` (m, m, s on the wave clock, degrees).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Number of synthetic points (Latin hypercube).
    #[arg(long, default_value_t = 50)]
    pub points: usize,
    /// Noise on the measured tilt angle, deg.
    #[arg(long, default_value_t = 0.5)]
    pub noise_deg: f64,
    /// Seed of the design, the noise and the restarts.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Optimiser restarts.
    #[arg(long, default_value_t = 8)]
    pub restarts: usize,
}

/// Reads `qx,qy,t_wave,tilt_deg` rows into GP data `[qx, qy, t_w] → tilt²` (rad²).
///
/// # Errors
/// A missing file, a wrong header, or a row that is not four finite numbers (naming the
/// line).
pub fn read_samples(path: &Path, period_secs: f64) -> Result<Dataset> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    // A spreadsheet's UTF-8 byte-order mark is not part of the header.
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        bail!("{}: empty file", path.display());
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    ensure!(
        cols == ["qx", "qy", "t_wave", "tilt_deg"],
        "{}: header must be `qx,qy,t_wave,tilt_deg`, got `{}`",
        path.display(),
        header.escape_debug()
    );
    let (mut inputs, mut targets) = (Vec::new(), Vec::new());
    for (i, line) in lines {
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("{} line {}: not a number", path.display(), i + 1))?;
        ensure!(
            v.len() == 4 && v.iter().all(|x| x.is_finite()),
            "{} line {}: expected 4 finite numbers, got `{line}`",
            path.display(),
            i + 1
        );
        inputs.extend_from_slice(&[v[0], v[1], v[2].rem_euclid(period_secs)]);
        targets.push(v[3].to_radians().powi(2));
    }
    ensure!(
        targets.len() >= 2,
        "{}: need at least 2 samples",
        path.display()
    );
    Ok(Dataset::from_flat(3, inputs, targets)?)
}

fn describe(gp: &GaussianProcess) -> String {
    gp.hyperparameter_names()
        .iter()
        .zip(gp.log_hyperparameters())
        .map(|(n, l)| format!("  {n:<28} {:.5e}", l.exp()))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Runs `train-gp`.
///
/// # Errors
/// Bad data or a failed fit or write.
pub fn run(args: &TrainArgs) -> Result<()> {
    let wave = match args.wave {
        WaveArg::Calm => WaveModel::calm(),
        WaveArg::Harsh => WaveModel::harsh(),
    };
    let period = wave.period_secs();
    let plan = SamplingPlan {
        n: args.points,
        noise_deg: args.noise_deg,
        seed: args.seed,
        ..SamplingPlan::default()
    };
    ensure!(args.points >= 2, "--points must be at least 2");
    ensure!(
        args.noise_deg.is_finite() && args.noise_deg >= 0.0,
        "--noise-deg must be a non-negative number"
    );
    let data = match &args.csv {
        Some(path) => read_samples(path, period)?,
        None => sample_wave(&wave, &plan)?,
    };
    let n = data.len();
    let fit = fit_tilt_gp(data, period, args.restarts, args.seed).context("fitting the GP")?;
    let gp = &fit.gp;
    println!("fitted a GP to {n} samples ({} restarts)", args.restarts);
    println!("hyperparameters:\n{}", describe(gp));
    println!(
        "log marginal likelihood: {:.4}",
        fit.log_marginal_likelihood
    );
    // Held out: fresh Latin hypercube points of the box against the wave model.
    let rmse = held_out_rmse(gp, &wave, &plan, 500, args.seed.wrapping_add(1))?;
    println!(
        "held-out RMSE against the {:?} wave over 500 fresh points: {rmse:.5} rad² ({:.2}°² equivalent)",
        args.wave,
        rmse * (180.0 / std::f64::consts::PI).powi(2)
    );
    gp.save_json(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("model written to {}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_byte_order_mark_before_the_header_is_not_part_of_it() {
        let dir = std::env::temp_dir().join(format!("dmpc-train-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("samples.csv");
        // As a spreadsheet saves "CSV UTF-8": EF BB BF, then the header.
        std::fs::write(
            &path,
            "\u{feff}qx,qy,t_wave,tilt_deg\n0.1,-0.2,2.5,2\n0.3,0.4,0.5,4\n",
        )
        .unwrap();
        let data = read_samples(&path, 2.0).unwrap();
        assert_eq!(data.len(), 2);
        // t_wave on the 2 s wave clock: 2.5 → 0.5; targets are tilt² in rad².
        assert_eq!(data.inputs(), &[0.1, -0.2, 0.5, 0.3, 0.4, 0.5]);
        let rad = |d: f64| d.to_radians().powi(2);
        assert!((data.targets()[0] - rad(2.0)).abs() < 1e-15);
        assert!((data.targets()[1] - rad(4.0)).abs() < 1e-15);
        // A header that still does not match shows its invisible characters.
        std::fs::write(&path, "qx,qy,t_wave,tilt_deg\u{200b}\n0.1,-0.2,2.5,2\n").unwrap();
        let e = format!("{:#}", read_samples(&path, 2.0).unwrap_err());
        assert!(e.contains(r"got `qx,qy,t_wave,tilt_deg\u{200b}`"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
