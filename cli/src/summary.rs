//! The summary of an experiment's trials: the cells that ran and their Markdown table
//! (written per experiment by `experiment` and in REPORT.md by [`crate::report`]).

use dmpc::experiment::{CellSummary, Experiment, TrialRecord, summarise};
use dmpc::realism::Preset;

/// The cells of [`summarise`] that hold at least one trial: with `--starts N` the starts
/// beyond N never ran, and their cells (all NaN) are left out of tables and reports.
#[must_use]
pub fn cells_that_ran(e: Experiment, records: &[TrialRecord]) -> Vec<CellSummary> {
    let mut cells = summarise(e, records);
    cells.retain(|c| c.trials > 0);
    cells
}

/// The summary of one experiment as a Markdown table.
#[must_use]
pub fn summary_table(e: Experiment, cells: &[CellSummary]) -> String {
    if e.is_sweep() {
        return sweep_table(e, cells);
    }
    let mut s = format!(
        "### {} ({} waves, A = {}°/m)\n\n| strategy | start | success [95 % CI] | tilt median [95 % CI] | vs cooperative [95 % CI] | linear KE | rotational KE | solve median MR / PF |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
        e.name(),
        if e == Experiment::Exp1 {
            "calm"
        } else {
            "harsh"
        },
        e.wave().amplitude_deg
    );
    for c in cells {
        let start = c.start.map_or("all".to_string(), |i| {
            let p = e.starts()[i];
            format!("({}, {})", p[0], p[1])
        });
        s.push_str(&format!(
            "| {} | {start} | {} | {:.2} J | {:.4} J | {:.0} / {:.0} µs |\n",
            c.strategy,
            outcome_cells(c),
            c.mean_linear_energy_j,
            c.mean_rotational_energy_j,
            c.multirotor_solve_median_us,
            c.platform_solve_median_us
        ));
    }
    s
}

/// The cells both tables share: `success [95 % CI] | tilt median [95 % CI] | vs cooperative [95 % CI]`.
fn outcome_cells(c: &CellSummary) -> String {
    let [lo, hi] = c.tilt_median_ci_deg;
    let tilt = if c.tilt_median_deg.is_finite() {
        format!("{:.1}° [{lo:.1}, {hi:.1}]", c.tilt_median_deg)
    } else {
        "—".into()
    };
    format!(
        "{}/{} {} | {tilt} | {}",
        c.successes,
        c.trials,
        success_interval(c),
        reduction(c)
    )
}

/// The success rate's 95 % Wilson interval, `[lo, hi] %` (MODEL.md §9's counts are small: 5/5
/// is 57-100 %).
fn success_interval(c: &CellSummary) -> String {
    let (lo, hi) = dmpc::stats::wilson_interval(c.successes, c.trials, dmpc::stats::Z_95);
    if lo.is_finite() {
        format!("[{:.0}, {:.0} %]", 100.0 * lo, 100.0 * hi)
    } else {
        "—".into()
    }
}

/// The change of the median tilt against cooperative, `−r` with `r` the reduction, and
/// its bootstrap interval (as changes: `[−hi, −lo]`).
fn reduction(c: &CellSummary) -> String {
    if c.tilt_reduction_vs_cooperative.is_finite() && c.strategy != dmpc::Strategy::Cooperative {
        let [lo, hi] = c.tilt_reduction_ci;
        let ci = if lo.is_finite() {
            format!(" [{:+.0}, {:+.0} %]", -100.0 * hi, -100.0 * lo)
        } else {
            String::new()
        };
        format!("{:+.0} %{ci}", -100.0 * c.tilt_reduction_vs_cooperative)
    } else {
        "—".into()
    }
}

/// A sweep's summary: one row per strategy and condition, over every start.
fn sweep_table(e: Experiment, cells: &[CellSummary]) -> String {
    let waves = if e == Experiment::Sea {
        "the deck of a vessel at sea"
    } else {
        "harsh waves unless A varies"
    };
    let mut s = format!(
        "### {} ({waves}; every start pooled)\n\n| strategy | condition | success [95 % CI] | tilt median [95 % CI] | vs cooperative [95 % CI] | touchdown time | messages lost | solve median MR / PF |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
        e.name()
    );
    for c in cells {
        let condition = e
            .conditions()
            .get(c.point)
            .map_or_else(|| "?".into(), |x| x.label());
        s.push_str(&format!(
            "| {} | {condition} | {} | {:.2} s | {:.0} % | {:.0} / {:.0} µs |\n",
            c.strategy,
            outcome_cells(c),
            c.touchdown_time_median_secs,
            100.0 * c.messages_dropped_fraction,
            c.multirotor_solve_median_us,
            c.platform_solve_median_us
        ));
    }
    s
}

/// The file stem of experiment `e`'s outputs under `preset`: `exp2` (ideal, as before
/// the realism model) or `exp2-testbed`.
#[must_use]
pub fn stem(e: Experiment, preset: Preset) -> String {
    match preset {
        Preset::Ideal => e.name().to_string(),
        Preset::Testbed => format!("{}-testbed", e.name()),
    }
}

/// The records of one preset.
#[must_use]
pub fn of_preset(records: &[TrialRecord], preset: Preset) -> Vec<TrialRecord> {
    records
        .iter()
        .filter(|r| r.key.realism == preset)
        .cloned()
        .collect()
}
