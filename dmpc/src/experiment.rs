//! The paper's experiments (MODEL.md §9) and our sweeps beyond them, as grids of trials, and
//! their statistics.
//!
//! An experiment is strategies × conditions × platform starts × seeded trials. The
//! paper's three experiments have one condition (the nominal one, on their wave); the
//! sweeps vary one quantity per condition: [`Experiment::Comms`] the goal link's drop
//! probability and latency, [`Experiment::Waves`] the wave amplitude A. Each trial is a
//! [`TrialConfig`] derived from a base configuration; its result is stored as one JSON
//! file named by its key, so a run can resume. [`summarise`] computes, per strategy and
//! start (paper experiments) or per strategy and condition (sweeps, pooled over starts),
//! the success rate, the touchdown tilt's median and IQR, the reduction of the median tilt
//! against `cooperative`, the mean kinetic energies and solve-time percentiles.

use serde::{Deserialize, Serialize};

mod provenance;

pub use provenance::{
    ConfigDifference, Fingerprint, PROGRAM_VERSION, RecordError, check_record, config_differences,
};

use crate::config::TrialConfig;
use crate::realism::{Preset, RealismConfig};
use crate::sim::TrialResult;
use crate::stats::{
    bootstrap_median_interval, bootstrap_reduction_interval, median, quantile, sorted_finite,
};
use crate::strategy::Strategy;
use crate::tilt::WaveModel;

/// One of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// Calm waves (A = 2.3), four strategies, six starts.
    Exp1,
    /// Harsh waves (A = 8), four strategies, six starts.
    Exp2,
    /// Harsh waves on a GP learned from 50 LHS points, three strategies, three starts.
    Exp3,
    /// Beyond the paper: harsh waves, cooperative and proposed, goal messages dropped with
    /// probability 0 to 50 %, delayed by 0 to 1 s, or lost in an outage of 0.5 to 3 s from
    /// [`OUTAGE_START_SECS`] (one quantity varied at a time).
    Comms,
    /// Beyond the paper: the four strategies of Experiment 2 as the wave amplitude A runs
    /// from 0 (a still deck) to 12 °/m (harsher than Experiment 2).
    Waves,
    /// Beyond the paper: the deck of a small vessel (the Otter) in a JONSWAP
    /// sea of significant height 0.1, 0.2 and 0.3 m (`[sea]`'s other numbers): the
    /// paper's timing logic on the deck oracle, on the paper's periodic GP learned from
    /// the minute before, and on the deck-motion predictor, against cooperative.
    Sea,
}

/// The condition of the trials at one point of an experiment: the base configuration, or
/// the base with one quantity replaced.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "axis", content = "value", rename_all = "kebab-case")]
pub enum Condition {
    /// The experiment's own configuration.
    Nominal,
    /// `channel.drop_probability`, in [0, 1].
    DropProbability(f64),
    /// `channel.latency_secs`, s (the jitter stays the base's).
    LatencySecs(f64),
    /// `wave.model.amplitude_deg`, deg/m.
    WaveAmplitudeDeg(f64),
    /// One outage of the goal link (both ways) of this many seconds, from
    /// [`OUTAGE_START_SECS`] (`channel.outages = [[t_0, t_0 + d]]`).
    OutageSecs(f64),
    /// At sea (`[sea]`, the base's or the default), with this significant wave height, m,
    /// and the landing logic at sea (`multirotor.gate.statistic = "max"`,
    /// `cap_at_holding = true`).
    SignificantHeightM(f64),
}

/// When the outages of the comms sweep start, trial s: before the descent of most
/// trials (landing is first allowed at 2.5-4 s from Experiment 2's starts), so an outage
/// of 1 s or more covers the approach's end and the descent.
pub const OUTAGE_START_SECS: f64 = 2.0;

impl Condition {
    /// The configuration under this condition.
    pub fn apply(self, c: &mut TrialConfig) {
        match self {
            Condition::Nominal => {}
            Condition::DropProbability(p) => c.channel.drop_probability = p,
            Condition::LatencySecs(l) => c.channel.latency_secs = l,
            Condition::WaveAmplitudeDeg(a) => c.wave.model.amplitude_deg = a,
            Condition::OutageSecs(d) => {
                c.channel.outages = vec![[OUTAGE_START_SECS, OUTAGE_START_SECS + d]];
            }
            Condition::SignificantHeightM(h) => {
                let sea = c.sea.get_or_insert_with(crate::sea::SeaConfig::default);
                sea.state.significant_height_m = h;
                // The landing logic at sea (docs/DECISIONS.md, "Landing on a heaving
                // deck"): the whole horizon quiet, the goal held at the holding altitude,
                // a deck quieter than 2° landed on whatever its rms, the deck's height
                // as measured.
                c.multirotor.gate.statistic = crate::config::GateStatistic::Max;
                c.multirotor.gate.cap_at_holding = true;
                c.multirotor.gate.open_below_deg = Some(SEA_OPEN_BELOW_DEG);
                c.multirotor.track_deck_heave = true;
                // The carrier is the vessel (Fossen's 3-DOF Otter), not the unicycle.
                c.platform.carrier = crate::config::CarrierKind::Usv;
            }
        }
    }

    /// The varied quantity's name (for axes and tables), `None` for [`Condition::Nominal`].
    #[must_use]
    pub fn axis(self) -> Option<&'static str> {
        match self {
            Condition::Nominal => None,
            Condition::DropProbability(_) => Some("goal-message drop probability (%)"),
            Condition::LatencySecs(_) => Some("goal-message latency (ms)"),
            Condition::WaveAmplitudeDeg(_) => Some("wave amplitude A (deg/m)"),
            Condition::OutageSecs(_) => Some("goal-link outage from 2 s (s)"),
            Condition::SignificantHeightM(_) => Some("significant wave height H_s (m)"),
        }
    }

    /// The varied quantity in its display unit (%, ms, deg/m); NaN for the nominal one.
    #[must_use]
    pub fn display_value(self) -> f64 {
        match self {
            Condition::Nominal => f64::NAN,
            Condition::DropProbability(p) => 100.0 * p,
            Condition::LatencySecs(l) => 1000.0 * l,
            Condition::WaveAmplitudeDeg(a)
            | Condition::OutageSecs(a)
            | Condition::SignificantHeightM(a) => a,
        }
    }

    /// A short label, e.g. `drop 20 %`, `latency 100 ms`, `A = 4 °/m`.
    #[must_use]
    pub fn label(self) -> String {
        // Rounded to 1e-3 so that 100 × 0.3 prints as 30, not 30.000000000000004.
        let v = (self.display_value() * 1e3).round() / 1e3;
        match self {
            Condition::Nominal => "nominal".into(),
            Condition::DropProbability(_) => format!("drop {v} %"),
            Condition::LatencySecs(_) => format!("latency {v} ms"),
            Condition::WaveAmplitudeDeg(_) => format!("A = {v} °/m"),
            Condition::OutageSecs(_) => format!("outage {v} s"),
            Condition::SignificantHeightM(_) => format!("H_s = {v} m"),
        }
    }
}

const NOMINAL: [Condition; 1] = [Condition::Nominal];

// Appended conditions keep the indices of the earlier ones (a trial's key names its
// condition by index, so old records resume).
const COMMS: [Condition; 20] = [
    Condition::DropProbability(0.0),
    Condition::DropProbability(0.1),
    Condition::DropProbability(0.2),
    Condition::DropProbability(0.3),
    Condition::DropProbability(0.4),
    Condition::DropProbability(0.5),
    Condition::LatencySecs(0.0),
    Condition::LatencySecs(0.05),
    Condition::LatencySecs(0.1),
    Condition::LatencySecs(0.15),
    Condition::LatencySecs(0.2),
    Condition::LatencySecs(0.3),
    Condition::LatencySecs(0.4),
    Condition::LatencySecs(0.5),
    Condition::LatencySecs(0.7),
    Condition::LatencySecs(1.0),
    Condition::OutageSecs(0.5),
    Condition::OutageSecs(1.0),
    Condition::OutageSecs(2.0),
    Condition::OutageSecs(3.0),
];

const WAVES: [Condition; 8] = [
    Condition::WaveAmplitudeDeg(0.0),
    Condition::WaveAmplitudeDeg(1.0),
    Condition::WaveAmplitudeDeg(2.3),
    Condition::WaveAmplitudeDeg(4.0),
    Condition::WaveAmplitudeDeg(6.0),
    Condition::WaveAmplitudeDeg(8.0),
    Condition::WaveAmplitudeDeg(10.0),
    Condition::WaveAmplitudeDeg(12.0),
];

/// The sea experiment's absolute gate threshold, deg: a deck predicted quieter than an
/// index of 2° (a 2° tilt, or a deck rising at 6 cm/s) is landed on.
pub const SEA_OPEN_BELOW_DEG: f64 = 2.0;

const SEA: [Condition; 3] = [
    Condition::SignificantHeightM(0.1),
    Condition::SignificantHeightM(0.2),
    Condition::SignificantHeightM(0.3),
];

impl Experiment {
    /// The paper's three (what `experiment all` runs).
    pub const ALL: [Experiment; 3] = [Experiment::Exp1, Experiment::Exp2, Experiment::Exp3];

    /// Our sweeps beyond the paper.
    pub const SWEEPS: [Experiment; 3] = [Experiment::Comms, Experiment::Waves, Experiment::Sea];

    /// Whether this is a sweep (several conditions, summarised per condition).
    #[must_use]
    pub fn is_sweep(self) -> bool {
        Experiment::SWEEPS.contains(&self)
    }

    /// `exp1`, `exp2`, `exp3`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Exp1 => "exp1",
            Experiment::Exp2 => "exp2",
            Experiment::Exp3 => "exp3",
            Experiment::Comms => "comms",
            Experiment::Waves => "waves",
            Experiment::Sea => "sea",
        }
    }

    /// The wave (a condition may change its amplitude).
    #[must_use]
    pub fn wave(self) -> WaveModel {
        match self {
            Experiment::Exp1 => WaveModel::calm(),
            _ => WaveModel::harsh(),
        }
    }

    /// The conditions compared; one, [`Condition::Nominal`], for the paper's experiments.
    #[must_use]
    pub fn conditions(self) -> &'static [Condition] {
        match self {
            Experiment::Exp1 | Experiment::Exp2 | Experiment::Exp3 => &NOMINAL,
            Experiment::Comms => &COMMS,
            Experiment::Waves => &WAVES,
            Experiment::Sea => &SEA,
        }
    }

    /// The strategies compared.
    #[must_use]
    pub fn strategies(self) -> &'static [Strategy] {
        match self {
            Experiment::Exp1 | Experiment::Exp2 | Experiment::Waves => &[
                Strategy::Cooperative,
                Strategy::UavTilt,
                Strategy::UsvTilt,
                Strategy::Proposed,
            ],
            Experiment::Exp3 => &[Strategy::Cooperative, Strategy::GpMeanVar, Strategy::GpMean],
            Experiment::Comms => &[Strategy::Cooperative, Strategy::Proposed],
            Experiment::Sea => &[
                Strategy::Cooperative,
                Strategy::Proposed,
                Strategy::GpMean,
                Strategy::Predictor,
            ],
        }
    }

    /// The platform's start positions (MODEL.md §9, our choice; the sweeps use Experiment 2's).
    #[must_use]
    pub fn starts(self) -> &'static [[f64; 2]] {
        match self {
            Experiment::Exp1 | Experiment::Exp2 | Experiment::Comms | Experiment::Waves => &[
                [1.0, 1.0],
                [1.0, -1.0],
                [-1.0, 1.0],
                [-1.0, -1.0],
                [1.0, 0.0],
                [-1.0, 0.0],
            ],
            Experiment::Exp3 => &[[0.5, 0.5], [0.5, -0.5], [-0.5, 0.0]],
            Experiment::Sea => &[[1.0, 1.0], [-1.0, 0.0], [1.0, -1.0]],
        }
    }
}

impl std::str::FromStr for Experiment {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Experiment::ALL
            .into_iter()
            .chain(Experiment::SWEEPS)
            .find(|e| e.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Experiment::ALL
                    .into_iter()
                    .chain(Experiment::SWEEPS)
                    .map(Experiment::name)
                    .collect();
                format!("unknown experiment `{s}` (valid: {})", names.join(", "))
            })
    }
}

/// One trial of an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialKey {
    /// The experiment.
    pub experiment: Experiment,
    /// The strategy.
    pub strategy: Strategy,
    /// Index of the condition in [`Experiment::conditions`] (0 for the paper's).
    #[serde(default)]
    pub point: usize,
    /// Index of the start in [`Experiment::starts`].
    pub start: usize,
    /// Trial number within the cell (also the seed offset).
    pub trial: usize,
    /// The realism model's preset it ran under (records without the field are `ideal`).
    #[serde(default)]
    pub realism: Preset,
}

impl TrialKey {
    /// A file-name-safe identifier, e.g. `exp2-proposed-s3-t4`, or for a sweep with the
    /// condition's index, `comms-proposed-p7-s3-t4`; under the testbed preset with
    /// `-testbed` after it.
    #[must_use]
    pub fn id(&self) -> String {
        let point = if self.experiment.is_sweep() {
            format!("-p{}", self.point)
        } else {
            String::new()
        };
        let realism = match self.realism {
            Preset::Ideal => "",
            Preset::Testbed => "-testbed",
        };
        format!(
            "{}-{}{point}-s{}-t{}{realism}",
            self.experiment.name(),
            self.strategy.name(),
            self.start,
            self.trial
        )
    }

    /// The condition (the nominal one for an index out of range).
    #[must_use]
    pub fn condition(&self) -> Condition {
        self.experiment
            .conditions()
            .get(self.point)
            .copied()
            .unwrap_or(Condition::Nominal)
    }

    /// The platform start.
    #[must_use]
    pub fn start_position(&self) -> [f64; 2] {
        self.experiment.starts()[self.start]
    }

    /// The trial's configuration: `base` with this experiment's wave, strategy, condition,
    /// start and seed. The seed depends on the start and trial number only, so every
    /// strategy of a cell, and every condition of a sweep, meets the same wave phases and
    /// noise (paired comparisons).
    #[must_use]
    ///
    /// Under [`Preset::Ideal`] every realism effect is off; under [`Preset::Testbed`] the
    /// base's `[realism]` tables hold (the testbed preset if the base has none). The seed
    /// is the same under both, so the two presets' trials pair up.
    pub fn config(&self, base: &TrialConfig) -> TrialConfig {
        let mut c = base.clone();
        c.realism = match self.realism {
            Preset::Ideal => RealismConfig::ideal(),
            Preset::Testbed if base.realism.is_ideal() => RealismConfig::testbed(),
            Preset::Testbed => base.realism.clone(),
        };
        c.strategy = self.strategy;
        c.wave.model = self.experiment.wave();
        self.condition().apply(&mut c);
        let [x, y] = self.start_position();
        c.platform.start[0] = x;
        c.platform.start[1] = y;
        c.seed = base
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add((self.start * 1000 + self.trial) as u64);
        c
    }
}

/// Every trial of `experiment`, `trials` per strategy, condition and start, under the
/// ideal preset.
#[must_use]
pub fn trial_keys(experiment: Experiment, trials: usize) -> Vec<TrialKey> {
    trial_keys_under(experiment, trials, Preset::Ideal)
}

/// Every trial of `experiment` under the realism preset `realism`.
#[must_use]
pub fn trial_keys_under(experiment: Experiment, trials: usize, realism: Preset) -> Vec<TrialKey> {
    let mut keys = Vec::new();
    for &strategy in experiment.strategies() {
        for point in 0..experiment.conditions().len() {
            for start in 0..experiment.starts().len() {
                for trial in 0..trials {
                    keys.push(TrialKey {
                        experiment,
                        strategy,
                        point,
                        start,
                        trial,
                        realism,
                    });
                }
            }
        }
    }
    keys
}

/// A stored trial: its key, result and provenance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Which trial.
    pub key: TrialKey,
    /// Its result.
    pub result: TrialResult,
    /// The fingerprint of the base configuration and program version it ran
    /// ([`Fingerprint::of_config`]); `None` in records written before fingerprints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint: Option<Fingerprint>,
    /// The program version that ran it ([`PROGRAM_VERSION`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<String>,
}

/// Statistics of one strategy at one start (or over all starts with `start = None`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// The strategy.
    pub strategy: Strategy,
    /// The condition's index in [`Experiment::conditions`].
    #[serde(default)]
    pub point: usize,
    /// The start index, or `None` for all starts together.
    pub start: Option<usize>,
    /// Trials.
    pub trials: usize,
    /// Successful landings.
    pub successes: usize,
    /// `successes / trials`.
    pub success_rate: f64,
    /// Median touchdown tilt over the trials that touched down, deg.
    pub tilt_median_deg: f64,
    /// Lower quartile, deg.
    pub tilt_q1_deg: f64,
    /// Upper quartile, deg.
    pub tilt_q3_deg: f64,
    /// `1 − median / median(cooperative)` at the same start(s), or NaN.
    pub tilt_reduction_vs_cooperative: f64,
    /// Median time of touchdown over the trials that touched down, s.
    pub touchdown_time_median_secs: f64,
    /// Mean over the trials of the fraction of goal messages lost (both directions).
    pub messages_dropped_fraction: f64,
    /// Mean of the trials' mean linear kinetic energy, J.
    pub mean_linear_energy_j: f64,
    /// Mean of the trials' mean rotational kinetic energy, J.
    pub mean_rotational_energy_j: f64,
    /// Median over the trials of the multirotor's median solve time, µs.
    pub multirotor_solve_median_us: f64,
    /// Largest 95th percentile of the multirotor's solve times, µs.
    pub multirotor_solve_p95_us: f64,
    /// Median over the trials of the platform's median solve time, µs.
    pub platform_solve_median_us: f64,
    /// Largest 95th percentile of the platform's solve times, µs.
    pub platform_solve_p95_us: f64,
    /// 95 % percentile-bootstrap interval of the median tilt, deg
    /// ([`crate::stats::bootstrap_median_interval`]).
    #[serde(default = "nan_pair", with = "crate::serde_nan::array_nan")]
    pub tilt_median_ci_deg: [f64; 2],
    /// 95 % bootstrap interval of the tilt reduction against cooperative
    /// ([`crate::stats::bootstrap_reduction_interval`]).
    #[serde(default = "nan_pair", with = "crate::serde_nan::array_nan")]
    pub tilt_reduction_ci: [f64; 2],
}

fn nan_pair() -> [f64; 2] {
    [f64::NAN; 2]
}

/// Resamples of the bootstrap intervals (the percentile's Monte Carlo error at 2.5 % is
/// then about √(0.025 · 0.975 / 2000) = 0.35 % of the probability).
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The bootstrap's seed of a cell (fixed, so a report is reproducible).
fn cell_seed(strategy: Strategy, point: usize, start: Option<usize>) -> u64 {
    let s = Strategy::ALL
        .iter()
        .position(|&x| x == strategy)
        .unwrap_or(0) as u64;
    0xB007_5EED ^ (s << 40) ^ ((point as u64) << 20) ^ start.map_or(0xFFFFF, |i| i as u64)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn dropped_fraction(t: &TrialResult) -> f64 {
    let sent = t.messages_to_platform.sent + t.messages_to_multirotor.sent;
    let dropped = t.messages_to_platform.dropped + t.messages_to_multirotor.dropped;
    if sent == 0 {
        f64::NAN
    } else {
        dropped as f64 / sent as f64
    }
}

fn cell(
    strategy: Strategy,
    point: usize,
    start: Option<usize>,
    records: &[&TrialRecord],
) -> CellSummary {
    let n = records.len();
    let successes = records.iter().filter(|r| r.result.success).count();
    let tilts = sorted_finite(records.iter().map(|r| r.result.touchdown_tilt_deg));
    let mr = sorted_finite(records.iter().map(|r| r.result.multirotor_solves.median_us));
    let pf = sorted_finite(records.iter().map(|r| r.result.platform_solves.median_us));
    let max = |v: Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
    CellSummary {
        strategy,
        point,
        start,
        trials: n,
        successes,
        success_rate: if n == 0 {
            f64::NAN
        } else {
            successes as f64 / n as f64
        },
        tilt_median_deg: quantile(&tilts, 0.5),
        tilt_q1_deg: quantile(&tilts, 0.25),
        tilt_q3_deg: quantile(&tilts, 0.75),
        tilt_reduction_vs_cooperative: f64::NAN,
        touchdown_time_median_secs: median(records.iter().map(|r| r.result.touchdown_time_secs)),
        messages_dropped_fraction: mean(
            records
                .iter()
                .map(|r| dropped_fraction(&r.result))
                .filter(|f| f.is_finite()),
        ),
        mean_linear_energy_j: mean(records.iter().map(|r| r.result.mean_linear_energy_j)),
        mean_rotational_energy_j: mean(records.iter().map(|r| r.result.mean_rotational_energy_j)),
        multirotor_solve_median_us: quantile(&mr, 0.5),
        multirotor_solve_p95_us: max(sorted_finite(
            records.iter().map(|r| r.result.multirotor_solves.p95_us),
        )),
        platform_solve_median_us: quantile(&pf, 0.5),
        platform_solve_p95_us: max(sorted_finite(
            records.iter().map(|r| r.result.platform_solves.p95_us),
        )),
        tilt_median_ci_deg: bootstrap_median_interval(
            &tilts,
            BOOTSTRAP_RESAMPLES,
            cell_seed(strategy, point, start),
        ),
        tilt_reduction_ci: nan_pair(),
    }
}

/// The cells of one experiment's records. For the paper's experiments: per strategy and
/// start, and per strategy over all starts (`start = None`). For a sweep: per strategy
/// and condition, over all starts. The tilt reduction is filled in against `cooperative`
/// in the same cell (condition and start).
#[must_use]
pub fn summarise(experiment: Experiment, records: &[TrialRecord]) -> Vec<CellSummary> {
    let mine: Vec<&TrialRecord> = records
        .iter()
        .filter(|r| r.key.experiment == experiment)
        .collect();
    let mut cells = Vec::new();
    for &strategy in experiment.strategies() {
        for point in 0..experiment.conditions().len() {
            let here = |r: &&TrialRecord| r.key.strategy == strategy && r.key.point == point;
            if !experiment.is_sweep() {
                for start in 0..experiment.starts().len() {
                    let rs: Vec<&TrialRecord> = mine
                        .iter()
                        .copied()
                        .filter(|r| here(r) && r.key.start == start)
                        .collect();
                    cells.push(cell(strategy, point, Some(start), &rs));
                }
            }
            let rs: Vec<&TrialRecord> = mine.iter().copied().filter(here).collect();
            cells.push(cell(strategy, point, None, &rs));
        }
    }
    let reference: Vec<(usize, Option<usize>, f64)> = cells
        .iter()
        .filter(|c| c.strategy == Strategy::Cooperative)
        .map(|c| (c.point, c.start, c.tilt_median_deg))
        .collect();
    let tilts_of = |strategy: Strategy, point: usize, start: Option<usize>| {
        sorted_finite(
            mine.iter()
                .filter(|r| {
                    r.key.strategy == strategy
                        && r.key.point == point
                        && start.is_none_or(|s| r.key.start == s)
                })
                .map(|r| r.result.touchdown_tilt_deg),
        )
    };
    for c in &mut cells {
        if let Some((_, _, m)) = reference
            .iter()
            .find(|(p, s, _)| *p == c.point && *s == c.start)
            && m.is_finite()
            && *m > 0.0
        {
            c.tilt_reduction_vs_cooperative = 1.0 - c.tilt_median_deg / m;
            if c.strategy != Strategy::Cooperative {
                c.tilt_reduction_ci = bootstrap_reduction_interval(
                    &tilts_of(c.strategy, c.point, c.start),
                    &tilts_of(Strategy::Cooperative, c.point, c.start),
                    BOOTSTRAP_RESAMPLES,
                    cell_seed(c.strategy, c.point, c.start) ^ 1,
                );
            }
        }
    }
    cells
}

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str = "id,experiment,strategy,start_x,start_y,trial,seed,outcome,success,\
touchdown_tilt_deg,touchdown_time_secs,touchdown_x_m,touchdown_y_m,touchdown_z_m,pad_x_m,pad_y_m,\
touchdown_speed_m_s,landing_allowed_secs,aborts,mean_linear_energy_j,mean_rotational_energy_j,\
platform_distance_m,multirotor_solve_median_us,multirotor_solve_p95_us,multirotor_failures,\
platform_solve_median_us,platform_solve_p95_us,platform_failures,messages_sent,messages_dropped,\
messages_rejected,lambda_w,lambda_v,wave_offset_secs,sim_duration_secs,condition,condition_value,\
realism";

/// One CSV row of a record (floats in Rust's shortest round-trip form).
#[must_use]
pub fn csv_row(r: &TrialRecord) -> String {
    let k = &r.key;
    let t = &r.result;
    let outcome = serde_json::to_value(t.outcome)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default();
    let f = |x: f64| format!("{x}");
    let fields = [
        k.id(),
        k.experiment.name().into(),
        k.strategy.name().into(),
        f(k.start_position()[0]),
        f(k.start_position()[1]),
        k.trial.to_string(),
        t.seed.to_string(),
        outcome,
        t.success.to_string(),
        f(t.touchdown_tilt_deg),
        f(t.touchdown_time_secs),
        f(t.touchdown_world_m[0]),
        f(t.touchdown_world_m[1]),
        f(t.touchdown_world_m[2]),
        f(t.touchdown_pad_m[0]),
        f(t.touchdown_pad_m[1]),
        f(t.touchdown_speed_m_s),
        f(t.landing_allowed_secs),
        t.aborts.to_string(),
        f(t.mean_linear_energy_j),
        f(t.mean_rotational_energy_j),
        f(t.platform_distance_m),
        f(t.multirotor_solves.median_us),
        f(t.multirotor_solves.p95_us),
        t.multirotor_solves.failures.to_string(),
        f(t.platform_solves.median_us),
        f(t.platform_solves.p95_us),
        t.platform_solves.failures.to_string(),
        (t.messages_to_platform.sent + t.messages_to_multirotor.sent).to_string(),
        (t.messages_to_platform.dropped + t.messages_to_multirotor.dropped).to_string(),
        t.messages_rejected.to_string(),
        f(t.platform_lambdas[0]),
        f(t.platform_lambdas[1]),
        f(t.wave_offset_secs),
        f(t.sim_duration_secs),
        k.condition().label(),
        f(k.condition().display_value()),
        k.realism.name().to_string(),
    ];
    fields.join(",")
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;
    use crate::sim::{Outcome, SolveTimeSummary};

    pub(crate) fn record(
        strategy: Strategy,
        start: usize,
        trial: usize,
        tilt: f64,
        success: bool,
    ) -> TrialRecord {
        let key = TrialKey {
            experiment: Experiment::Exp2,
            strategy,
            point: 0,
            start,
            trial,
            realism: Default::default(),
        };
        TrialRecord {
            key,
            fingerprint: None,
            version: None,
            result: TrialResult {
                strategy: strategy.name().into(),
                seed: 0,
                platform_start: key.start_position(),
                wave_amplitude_deg: 8.0,
                wave_offset_secs: 0.0,
                outcome: if success {
                    Outcome::Success
                } else {
                    Outcome::TooSteep
                },
                success,
                touchdown_tilt_deg: tilt,
                touchdown_time_secs: 3.0,
                touchdown_world_m: [0.0; 3],
                touchdown_pad_m: [0.0; 2],
                touchdown_speed_m_s: 0.3,
                landing_allowed_secs: 2.0,
                aborts: 0,
                gave_up: None,
                stale_goal_periods: 0,
                mean_linear_energy_j: tilt,
                mean_rotational_energy_j: 2.0 * tilt,
                platform_distance_m: 1.0,
                multirotor_solves: SolveTimeSummary {
                    median_us: 100.0 + tilt,
                    p95_us: 200.0 + tilt,
                    ..SolveTimeSummary::default()
                },
                platform_solves: SolveTimeSummary::default(),
                messages_to_platform: Default::default(),
                messages_to_multirotor: Default::default(),
                messages_rejected: 0,
                messages_malformed: 0,
                messages_unknown_sender: 0,
                platform_lambdas: [0.0, 0.0],
                platform_lambda_h: 0.0,
                sim_duration_secs: 3.0,
            },
        }
    }

    #[test]
    fn statistics_on_known_inputs() {
        // Cooperative at start 0: tilts 10, 20, 30, 40 (two failures); proposed: 1, 2, 3, 4.
        let mut rs = Vec::new();
        for (i, t) in [10.0, 20.0, 30.0, 40.0].into_iter().enumerate() {
            rs.push(record(Strategy::Cooperative, 0, i, t, t < 25.0));
            rs.push(record(Strategy::Proposed, 0, i, t / 10.0, true));
        }
        let cells = summarise(Experiment::Exp2, &rs);
        let get = |s, start| {
            cells
                .iter()
                .find(|c| c.strategy == s && c.start == start)
                .unwrap()
        };
        let c = get(Strategy::Cooperative, Some(0));
        assert_eq!((c.trials, c.successes), (4, 2));
        assert!((c.success_rate - 0.5).abs() < 1e-15);
        // Linear-interpolated quartiles of 10, 20, 30, 40: 17.5, 25, 32.5.
        assert!((c.tilt_median_deg - 25.0).abs() < 1e-12);
        assert!((c.tilt_q1_deg - 17.5).abs() < 1e-12 && (c.tilt_q3_deg - 32.5).abs() < 1e-12);
        assert!((c.mean_rotational_energy_j - 50.0).abs() < 1e-12);
        assert!((c.multirotor_solve_median_us - 125.0).abs() < 1e-12);
        assert!((c.multirotor_solve_p95_us - 240.0).abs() < 1e-12);
        let p = get(Strategy::Proposed, Some(0));
        assert!((p.tilt_reduction_vs_cooperative - 0.9).abs() < 1e-12);
        assert!(c.tilt_reduction_vs_cooperative.abs() < 1e-15);
        // The all-starts cell pools the same trials; an empty cell is NaN, not a panic.
        assert_eq!(get(Strategy::Proposed, None).trials, 4);
        let empty = get(Strategy::UavTilt, Some(3));
        assert_eq!(empty.trials, 0);
        assert!(empty.success_rate.is_nan() && empty.tilt_median_deg.is_nan());
    }

    #[test]
    fn keys_configs_and_csv_rows() {
        let keys = trial_keys(Experiment::Exp2, 5);
        assert_eq!(keys.len(), 4 * 6 * 5);
        assert_eq!(
            trial_keys(Experiment::Exp1, 5).len()
                + keys.len()
                + trial_keys(Experiment::Exp3, 5).len(),
            285
        );
        let k = keys[7];
        let c = k.config(&TrialConfig::default());
        assert_eq!(c.strategy, k.strategy);
        assert_eq!(
            [c.platform.start[0], c.platform.start[1]],
            k.start_position()
        );
        // Same start and trial: same seed whatever the strategy.
        let other = TrialKey {
            strategy: Strategy::Proposed,
            ..k
        };
        assert_eq!(other.config(&TrialConfig::default()).seed, c.seed);
        let row = csv_row(&record(Strategy::Proposed, 1, 2, 3.5, true));
        assert_eq!(row.split(',').count(), CSV_HEADER.split(',').count());
        assert!(row.starts_with("exp2-proposed-s1-t2,exp2,proposed,1,-1,2,0,success,true,3.5,"));
    }

    #[test]
    fn sweeps_vary_one_quantity_with_paired_seeds() {
        let base = TrialConfig::default();
        let keys = trial_keys(Experiment::Comms, 2);
        assert_eq!(keys.len(), 2 * 20 * 6 * 2);
        assert_eq!(trial_keys(Experiment::Waves, 1).len(), 4 * 8 * 6);
        let ids: std::collections::HashSet<String> = keys.iter().map(TrialKey::id).collect();
        assert_eq!(ids.len(), keys.len(), "ids are unique");
        let at = |point: usize| TrialKey {
            experiment: Experiment::Comms,
            strategy: Strategy::Proposed,
            point,
            start: 2,
            trial: 1,
            realism: Default::default(),
        };
        let c3 = at(3).config(&base);
        assert_eq!(c3.channel.drop_probability, 0.3);
        assert_eq!(c3.channel.latency_secs, base.channel.latency_secs);
        let c9 = at(9).config(&base);
        assert_eq!(
            (c9.channel.latency_secs, c9.channel.drop_probability),
            (0.15, 0.0)
        );
        assert_eq!(c9.wave.model.amplitude_deg, 8.0);
        assert_eq!(c3.seed, c9.seed, "paired seeds across conditions");
        assert_eq!(at(9).id(), "comms-proposed-p9-s2-t1");
        assert_eq!(at(3).condition().label(), "drop 30 %");
        assert_eq!(at(9).condition().label(), "latency 150 ms");
        // The appended conditions: latency up to 1 s, outages from 2 s.
        assert_eq!(at(15).config(&base).channel.latency_secs, 1.0);
        let c18 = at(18).config(&base);
        assert_eq!(c18.channel.outages, vec![[2.0, 4.0]]);
        assert_eq!(c18.channel.latency_secs, base.channel.latency_secs);
        assert_eq!(at(18).condition().label(), "outage 2 s");
        assert_eq!(c18.seed, c9.seed);
        let w = TrialKey {
            experiment: Experiment::Waves,
            point: 2,
            ..at(0)
        };
        assert_eq!(w.config(&base).wave.model.amplitude_deg, 2.3);
        // A paper experiment's key has no condition index in its id (old files resume).
        assert_eq!(keys_of_exp2_id(), "exp2-proposed-s1-t2");
        let old = r#"{"experiment":"exp1","strategy":"proposed","start":1,"trial":2}"#;
        let k: TrialKey = serde_json::from_str(old).unwrap();
        assert_eq!((k.point, k.condition()), (0, Condition::Nominal));
    }

    fn keys_of_exp2_id() -> String {
        record(Strategy::Proposed, 1, 2, 1.0, true).key.id()
    }

    #[test]
    fn sweep_cells_pool_starts_per_condition() {
        // Two conditions of the comms sweep, three starts, tilts known per condition.
        let mut rs = Vec::new();
        for point in [0, 4] {
            for start in 0..3 {
                for s in [Strategy::Cooperative, Strategy::Proposed] {
                    let mut r = record(s, start, 0, 0.0, true);
                    r.key.experiment = Experiment::Comms;
                    r.key.point = point;
                    let tilt = (1 + start + 10 * point) as f64;
                    r.result.touchdown_tilt_deg = if s == Strategy::Proposed {
                        tilt / 4.0
                    } else {
                        tilt
                    };
                    r.result.success = !(point == 4 && start == 0 && s == Strategy::Cooperative);
                    r.result.messages_to_platform.sent = 10;
                    r.result.messages_to_platform.dropped = point as u64;
                    rs.push(r);
                }
            }
        }
        let cells = summarise(Experiment::Comms, &rs);
        assert_eq!(cells.len(), 2 * 20, "one cell per strategy and condition");
        assert!(cells.iter().all(|c| c.start.is_none()));
        let get = |s, p| {
            cells
                .iter()
                .find(|c| c.strategy == s && c.point == p)
                .unwrap()
        };
        let c = get(Strategy::Cooperative, 4);
        assert_eq!((c.trials, c.successes), (3, 2));
        assert!((c.tilt_median_deg - 42.0).abs() < 1e-12);
        assert!((c.messages_dropped_fraction - 0.4).abs() < 1e-12);
        let p = get(Strategy::Proposed, 4);
        assert!((p.tilt_reduction_vs_cooperative - 0.75).abs() < 1e-12);
        assert!((get(Strategy::Proposed, 0).tilt_median_deg - 0.5).abs() < 1e-12);
        assert_eq!(get(Strategy::Proposed, 7).trials, 0);
    }

    #[test]
    fn records_round_trip_through_json() {
        let r = record(Strategy::UsvTilt, 4, 1, 7.25, true);
        let text = serde_json::to_string(&r).unwrap();
        let back: TrialRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        // A time-out has NaN fields (JSON null); they come back as NaN.
        let mut t = record(Strategy::Cooperative, 0, 0, f64::NAN, false);
        t.result.touchdown_world_m = [f64::NAN; 3];
        let text = serde_json::to_string(&t).unwrap();
        assert!(text.contains("null"));
        let back: TrialRecord = serde_json::from_str(&text).unwrap();
        assert!(
            back.result.touchdown_tilt_deg.is_nan() && back.result.touchdown_world_m[2].is_nan()
        );
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
    }
}
