//! The `sea` experiment's own part of REPORT.md (issue 21): per sea state and strategy,
//! how the trials ended, the touchdown tilt, the touchdown speed relative to the heaving
//! deck, and the wait from "landing allowed" to touchdown; then, from those numbers, which
//! strategy works in which sea and why (or that none does).

use std::fmt::Write as _;

use dmpc::experiment::{Experiment, TrialRecord};
use dmpc::{Outcome, Strategy};

/// The median of the finite values (NaN if none).
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    dmpc::sim::quantile(&v, 0.5)
}

/// One cell: a strategy at one sea state.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct SeaCell {
    /// Trials.
    pub trials: usize,
    /// Landed.
    pub successes: usize,
    /// Touched down faster than the limit relative to the deck.
    pub too_fast: usize,
    /// No touchdown before the time limit.
    pub timed_out: usize,
    /// Any other failure (missed the pad, too steep, gave up, slipped, ...).
    pub other: usize,
    /// Median touchdown tilt, deg (touchdowns only).
    pub tilt_median_deg: f64,
    /// Median touchdown speed relative to the deck, m/s (touchdowns only).
    pub speed_median_m_s: f64,
    /// Median wait from landing allowed to touchdown, s (touchdowns only).
    pub wait_median_secs: f64,
}

/// The cell of `strategy` at condition `point` under `records` (the ideal preset's).
#[must_use]
pub fn cell(records: &[&TrialRecord], strategy: Strategy, point: usize) -> SeaCell {
    let mine: Vec<&TrialRecord> = records
        .iter()
        .copied()
        .filter(|r| r.key.experiment == Experiment::Sea && r.key.strategy == strategy)
        .filter(|r| r.key.point == point)
        .collect();
    let count = |o: Outcome| mine.iter().filter(|r| r.result.outcome == o).count();
    let successes = mine.iter().filter(|r| r.result.success).count();
    let too_fast = count(Outcome::TooFast);
    let timed_out = count(Outcome::TimedOut);
    let touched: Vec<&&TrialRecord> = mine
        .iter()
        .filter(|r| r.result.touchdown_time_secs.is_finite())
        .collect();
    SeaCell {
        trials: mine.len(),
        successes,
        too_fast,
        timed_out,
        other: mine.len() - successes - too_fast - timed_out,
        tilt_median_deg: median(
            touched
                .iter()
                .map(|r| r.result.touchdown_tilt_deg)
                .collect(),
        ),
        speed_median_m_s: median(
            touched
                .iter()
                .map(|r| r.result.touchdown_speed_m_s)
                .collect(),
        ),
        wait_median_secs: median(
            touched
                .iter()
                .map(|r| r.result.touchdown_time_secs - r.result.landing_allowed_secs)
                .collect(),
        ),
    }
}

/// The table and the findings, Markdown.
#[must_use]
pub fn section(records: &[&TrialRecord]) -> String {
    let e = Experiment::Sea;
    let mut md = String::from(
        "**How the sea trials ended** (touchdown speed is relative to the heaving deck, limit 0.5 m/s; the wait runs from landing allowed to touchdown):\n\n| sea | strategy | landed | too fast | timed out | other | median tilt (°) | median touchdown speed (m/s) | median wait (s) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let mut best: Vec<(String, Vec<(Strategy, SeaCell)>)> = Vec::new();
    for (point, condition) in e.conditions().iter().enumerate() {
        let mut all: Vec<(Strategy, SeaCell)> = Vec::new();
        for &s in e.strategies() {
            let c = cell(records, s, point);
            if c.trials == 0 {
                continue;
            }
            let _ = writeln!(
                md,
                "| {} | {s} | {}/{} | {} | {} | {} | {:.1} | {:.2} | {:.2} |",
                condition.label(),
                c.successes,
                c.trials,
                c.too_fast,
                c.timed_out,
                c.other,
                c.tilt_median_deg,
                c.speed_median_m_s,
                c.wait_median_secs
            );
            all.push((s, c));
        }
        let most = all.iter().map(|(_, c)| c.successes).max().unwrap_or(0);
        all.retain(|(_, c)| c.successes == most);
        best.push((condition.label(), all));
    }
    md.push_str("\n**Which strategy works in which sea, from these numbers:**\n\n");
    for (label, top) in best {
        let Some((_, first)) = top.first() else {
            continue;
        };
        let names: Vec<String> = top
            .iter()
            .map(|(s, c)| {
                format!(
                    "{s} (median tilt {:.1}°, speed {:.2} m/s)",
                    c.tilt_median_deg, c.speed_median_m_s
                )
            })
            .collect();
        if 2 * first.successes > first.trials {
            let _ = writeln!(
                md,
                "- {label}: most landings ({}/{}): {}.",
                first.successes,
                first.trials,
                names.join(", ")
            );
        } else {
            let _ = writeln!(
                md,
                "- {label}: no strategy lands in most trials; the best ({}/{}): {}.",
                first.successes,
                first.trials,
                names.join(", ")
            );
        }
    }
    for &s in e.strategies() {
        let cells: Vec<SeaCell> = (0..e.conditions().len())
            .map(|p| cell(records, s, p))
            .collect();
        let trials: usize = cells.iter().map(|c| c.trials).sum();
        if trials == 0 {
            continue;
        }
        let fast: usize = cells.iter().map(|c| c.too_fast).sum();
        let timed: usize = cells.iter().map(|c| c.timed_out).sum();
        let failed: usize = cells.iter().map(|c| c.trials - c.successes).sum();
        let why = failure_finding(trials, failed, fast, timed);
        let _ = writeln!(
            md,
            "- {s} over all seas: {fast} of {trials} too fast, {timed} timed out; {why}."
        );
    }
    md
}

/// What a strategy's failures over all seas say, from their counts: none; most trials timed
/// out; a third or more too fast; else what most of the failures were, or that no cause
/// dominates.
fn failure_finding(trials: usize, failed: usize, fast: usize, timed: usize) -> String {
    if failed == 0 {
        "it lands every time".into()
    } else if timed * 2 > trials {
        "most of its trials time out: it never sees a quiet moment coming and holds above the deck (safe, but it does not land)".into()
    } else if fast * 3 > trials {
        "a third or more of its touchdowns are too fast: the deck rises into the descending vehicle at contact (it descends at about 0.25-0.45 m/s; the deck's rise comes on top)".into()
    } else if fast * 2 > failed {
        format!(
            "{fast} of its {failed} failures are touchdowns too fast: the deck rose into the descending vehicle at contact"
        )
    } else if timed * 2 > failed {
        format!(
            "{timed} of its {failed} failures are time-outs: it held above the deck waiting for a quiet moment"
        )
    } else {
        format!("its {failed} failures are spread over the causes")
    }
}

#[cfg(test)]
mod tests {
    use super::failure_finding;

    #[test]
    fn a_finding_says_what_the_failures_were() {
        // The testbed's proposed on 2026-12-24: all 7 failures too fast, under a third of
        // its 27 trials (the old wording called them "spread over the causes").
        assert!(
            failure_finding(27, 7, 7, 0).starts_with("7 of its 7 failures are touchdowns too fast")
        );
        assert_eq!(failure_finding(27, 0, 0, 0), "it lands every time");
        assert!(failure_finding(27, 15, 0, 15).starts_with("most of its trials time out"));
        assert!(failure_finding(27, 11, 10, 1).starts_with("a third or more"));
        assert!(failure_finding(27, 6, 1, 4).starts_with("4 of its 6 failures are time-outs"));
        assert_eq!(
            failure_finding(27, 6, 2, 2),
            "its 6 failures are spread over the causes"
        );
    }
}
