//! `dmpc-cli train-gp`: the Experiment 3 data set (or recorded samples from CSV), the
//! GP fit, and its model file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use dmpc::learn::{SamplingPlan, fit_tilt_gp, held_out_rmse, sample_wave};
use dmpc::tilt::{TiltMap, WaveModel};
use gp::{Dataset, GaussianProcess};

use crate::trial_args::WaveArg;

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
    /// Number of synthetic points (Latin hypercube; not with `--csv`, whose rows are the
    /// data).
    #[arg(long, default_value_t = 50, conflicts_with = "csv")]
    pub points: usize,
    /// Noise added to the synthetic set's tilt angle, deg (not with `--csv`: recorded
    /// samples carry their own noise).
    #[arg(long, default_value_t = 0.5, conflicts_with = "csv")]
    pub noise_deg: f64,
    /// Seed of the design, the noise and the restarts.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Optimiser restarts.
    #[arg(long, default_value_t = 8)]
    pub restarts: usize,
    /// Fit a seeded random subset of this many CSV rows (the `--seed` stream): an exact GP
    /// takes at most `gp::MAX_EXACT_POINTS` points.
    #[arg(long)]
    pub subsample: Option<usize>,
}

/// Reads `qx,qy,t_wave,tilt_deg` rows into GP data `[qx, qy, t_w] → tilt²` (rad²),
/// passing the number of data rows to `check_rows` before parsing any.
///
/// # Errors
/// A missing file, a wrong header, `check_rows`' error, or a row that is not four finite
/// numbers (naming the line).
pub fn read_samples(
    path: &Path,
    period_secs: f64,
    check_rows: impl FnOnce(usize) -> Result<()>,
) -> Result<Dataset> {
    let text = crate::files::read_text(path, crate::files::SAMPLES_CSV_BYTES, "sample CSV")?;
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
    let rows = lines.clone().count();
    check_rows(rows)?;
    let (mut inputs, mut targets) = (Vec::with_capacity(3 * rows), Vec::with_capacity(rows));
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

/// Likelihood evaluations per start of a fit: at most 60 (27, 44, 54 and 66 measured at
/// n = 250, 500, 1000 and 2000 with `train-gp --restarts 0`).
const EVALUATIONS_PER_START: f64 = 60.0;
/// Wall-clock flops per second of a likelihood evaluation's O(n³) work
/// ([`gp::fit_flops_per_evaluation`], `(4/3) n³`), measured with `train-gp --restarts 0`
/// (test profile, one thread, on a 2-core machine at a load of ~6): 0.68 s per evaluation
/// at n = 2000 (15.8 GFLOP/s), 0.13 s at 1000 (10.3), 24 ms at 500 (6.9), 7.3 ms at 250
/// (2.9, where the O(n²) terms still count). 8 GFLOP/s puts every one of them within a
/// factor of two (docs/DECISIONS.md).
const FIT_FLOPS_PER_SEC: f64 = 8e9;
/// Peak memory of a fit per entry of the `n × n` covariance matrix, bytes: the matrix,
/// its factor, `K⁻¹` and the gradient's work matrices, about ten `n × n` arrays of
/// doubles (peak resident set 417 MB at n = 2000, 102 MB at 1000, both about 20 MB above
/// `80 n²`).
const FIT_BYTES_PER_ENTRY: f64 = 80.0;

/// The time (s) and peak memory (bytes) a fit of `n` points with `starts` starts is
/// expected to take: `starts · 60 · (4/3) n³ / 8e9` s and `80 n²` bytes.
fn fit_estimate(n: usize, starts: usize) -> (f64, f64) {
    let secs =
        gp::fit_flops_per_evaluation(n) * EVALUATIONS_PER_START * starts as f64 / FIT_FLOPS_PER_SEC;
    (secs, FIT_BYTES_PER_ENTRY * (n as f64).powi(2))
}

/// The exact GP's size check with what to do instead, in `train-gp`'s terms, and the
/// time a fit of `n` points would take at the measured speed ([`fit_estimate`]).
fn check_fit_size(what: &str, n: usize, starts: usize) -> Result<()> {
    gp::check_exact_size(what, n).map_err(|e| {
        let (secs, _) = fit_estimate(n, starts);
        anyhow::anyhow!(
            "{e}\n(a fit of {n} points with {starts} starts would take about {} on one core; use --subsample N with N ≤ {} on recorded data, or fewer --points)",
            human_secs(secs),
            gp::MAX_EXACT_POINTS
        )
    })
}

/// Checks `--out` before the fit: not a directory, not the `--csv` input, and a file that
/// can be opened for writing (a file created by the check is removed again).
///
/// # Errors
/// Naming `--out` and the cause.
fn check_out(out: &Path, csv: Option<&Path>) -> Result<()> {
    let name = out.display();
    ensure!(
        !out.is_dir(),
        "--out {name}: is a directory; give the model file's name (e.g. {})",
        out.join("gp.json").display()
    );
    if let Some(csv) = csv
        && let (Ok(a), Ok(b)) = (out.canonicalize(), csv.canonicalize())
    {
        ensure!(
            a != b,
            "--out {name}: is the --csv input; the model would overwrite the samples"
        );
    }
    let existed = out.exists();
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(out)
        .with_context(|| format!("--out {name}: cannot be written"))?;
    if !existed {
        std::fs::remove_file(out)
            .with_context(|| format!("--out {name}: removing the check's file"))?;
    }
    Ok(())
}

/// `bytes` in kB, MB or GB.
fn human_bytes(bytes: f64) -> String {
    match bytes {
        b if b < 1e6 => format!("{:.0} kB", b / 1e3),
        b if b < 1e9 => format!("{:.0} MB", b / 1e6),
        b => format!("{:.1} GB", b / 1e9),
    }
}

fn human_secs(secs: f64) -> String {
    match secs {
        s if s < 120.0 => format!("{s:.0} s"),
        s if s < 7200.0 => format!("{:.0} min", s / 60.0),
        s if s < 86400.0 * 3.0 => format!("{:.0} h", s / 3600.0),
        s => format!("{:.0} days", s / 86400.0),
    }
}

/// A progress bar on stderr over the fit's starts (hidden when stderr is not a terminal).
fn fit_bar(n: usize, starts: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(starts as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} start {pos}/{len}, {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // Printed even when the bar is hidden (stderr not a terminal), so a long fit is seen.
    let (secs, bytes) = fit_estimate(n, starts);
    eprintln!(
        "fitting an exact GP to {n} samples: {starts} starts, O(n³) per likelihood evaluation; expect {} on one core and {} of memory",
        if secs < 1.0 {
            "under a second".to_owned()
        } else {
            format!("about {}", human_secs(secs))
        },
        human_bytes(bytes)
    );
    bar
}

/// Runs `train-gp`.
///
/// # Errors
/// Bad data or sizes, a failed fit or write.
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
    ensure!(
        args.restarts <= gp::MAX_RESTARTS,
        "--restarts {}: at most {}",
        args.restarts,
        gp::MAX_RESTARTS
    );
    let starts = args.restarts + 1;
    check_out(&args.out, args.csv.as_deref())?;
    let data = match (&args.csv, args.subsample) {
        (Some(path), None) => read_samples(path, period, |rows| {
            check_fit_size(&format!("{} (rows)", path.display()), rows, starts)
        })?,
        (Some(path), Some(k)) => {
            ensure!(k >= 2, "--subsample must keep at least 2 rows");
            check_fit_size("--subsample", k, starts)?;
            let all = read_samples(path, period, |_| Ok(()))?;
            if k > all.len() {
                eprintln!(
                    "warning: --subsample {k}: {} has only {} rows; fitting all of them",
                    path.display(),
                    all.len()
                );
            }
            all.subsample(k, args.seed)?
        }
        (None, Some(_)) => {
            bail!("--subsample picks rows of --csv data; for synthetic data give --points")
        }
        (None, None) => {
            check_fit_size("--points", args.points, starts)?;
            sample_wave(&wave, &plan)?
        }
    };
    let n = data.len();
    let bar = fit_bar(n, starts);
    let (t0, mut evaluations) = (std::time::Instant::now(), 0usize);
    let fit = fit_tilt_gp(data, period, args.restarts, args.seed, &mut |p| {
        evaluations += 1;
        bar.set_position(p.start as u64);
        bar.set_message(format!("{} evaluations", p.evaluations));
    })
    .context("fitting the GP")?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "fit: {evaluations} likelihood evaluations in {secs:.2} s ({:.1} ms each)",
        1e3 * secs / evaluations.max(1) as f64
    );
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
    fn the_fit_estimate_is_the_measured_rate_per_unit_of_cubic_work() {
        // 60 evaluations of (4/3) 2000³ flops at 8 GFLOP/s; ten 2000 × 2000 matrices.
        let (secs, bytes) = fit_estimate(2000, 1);
        assert!((secs - 80.0).abs() < 1e-9, "{secs}");
        assert!((bytes - 320e6).abs() < 1e-3, "{bytes}");
        let (secs, _) = fit_estimate(1000, 9);
        assert_eq!(human_secs(secs), "90 s");
    }

    #[test]
    fn out_is_checked_before_the_fit() {
        let dir = std::env::temp_dir().join(format!("dmpc-train-out-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = check_out(&dir, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "--out {}: is a directory; give the model file's name (e.g. {})",
                dir.display(),
                dir.join("gp.json").display()
            )
        );
        let model = dir.join("gp.json");
        check_out(&model, None).unwrap();
        assert!(!model.exists(), "the check leaves no file behind");
        std::fs::write(&model, "kept").unwrap();
        check_out(&model, None).unwrap();
        assert_eq!(std::fs::read_to_string(&model).unwrap(), "kept");
        let e = check_out(&model, Some(&model)).unwrap_err();
        assert!(
            e.to_string()
                .ends_with(": is the --csv input; the model would overwrite the samples"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
        let data = read_samples(&path, 2.0, |_| Ok(())).unwrap();
        assert_eq!(data.len(), 2);
        // t_wave on the 2 s wave clock: 2.5 → 0.5; targets are tilt² in rad².
        assert_eq!(data.inputs(), &[0.1, -0.2, 0.5, 0.3, 0.4, 0.5]);
        let rad = |d: f64| d.to_radians().powi(2);
        assert!((data.targets()[0] - rad(2.0)).abs() < 1e-15);
        assert!((data.targets()[1] - rad(4.0)).abs() < 1e-15);
        // A header that still does not match shows its invisible characters.
        std::fs::write(&path, "qx,qy,t_wave,tilt_deg\u{200b}\n0.1,-0.2,2.5,2\n").unwrap();
        let e = format!("{:#}", read_samples(&path, 2.0, |_| Ok(())).unwrap_err());
        assert!(e.contains(r"got `qx,qy,t_wave,tilt_deg\u{200b}`"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
