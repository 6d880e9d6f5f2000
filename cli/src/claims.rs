//! The paper's claims (MODEL.md §9) checked against our numbers: each claim's mark computed
//! from the summary in the claim's own direction, the paper | ideal | testbed table of
//! REPORT.md, and a paragraph per claim saying whether the testbed reproduces it and why.

use std::fmt::Write as _;

use dmpc::experiment::{CellSummary, Experiment, TrialRecord};
use dmpc::realism::Preset;
use dmpc::{Outcome, Strategy};

/// One claim of the paper with our check of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Claim {
    /// What the paper says, in words.
    pub claim: &'static str,
    /// The paper's number.
    pub paper: &'static str,
    /// Whether our numbers reproduce it in kind.
    pub ok: bool,
    /// Our numbers.
    pub ours: String,
    /// The strategies it is about.
    pub strategies: &'static [Strategy],
}

/// What the paper reports per experiment (MODEL.md §9).
#[must_use]
pub fn paper_says(e: Experiment) -> &'static str {
    match e {
        Experiment::Exp1 => {
            "every strategy lands 100 %; proposed lowers the touchdown tilt by 71-83 % against cooperative."
        }
        Experiment::Exp2 => {
            "proposed lowers the touchdown tilt by 68-89 % and raises the success rate by 53 points over cooperative; uav-tilt raises it by 17 points; proposed spends more linear and less rotational kinetic energy."
        }
        Experiment::Exp3 => {
            "gp-mean lowers the tilt by 23-32 % and raises success by 53 points over cooperative; gp-mean-var can land at a higher tilt than gp-mean."
        }
        Experiment::Comms | Experiment::Waves | Experiment::Sea => "",
    }
}

fn get(cells: &[CellSummary], s: Strategy, start: Option<usize>) -> Option<&CellSummary> {
    cells.iter().find(|c| c.strategy == s && c.start == start)
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.0} %", 100.0 * x)
    } else {
        "—".into()
    }
}

/// A reduction's 95 % bootstrap interval, `[lo, hi] %`.
fn ci_pct(ci: [f64; 2]) -> String {
    if ci[0].is_finite() {
        format!("[{:.0}, {:.0} %]", 100.0 * ci[0], 100.0 * ci[1])
    } else {
        "[—]".into()
    }
}

/// The numbers of one experiment's summary the claims read.
struct Numbers<'a> {
    e: Experiment,
    cells: &'a [CellSummary],
}

impl Numbers<'_> {
    fn cell(&self, s: Strategy, start: Option<usize>) -> Option<&CellSummary> {
        get(self.cells, s, start)
    }

    /// The tilt reductions of `s` against cooperative at each start.
    fn reductions(&self, s: Strategy) -> Vec<f64> {
        (0..self.e.starts().len())
            .filter_map(|i| {
                self.cell(s, Some(i))
                    .map(|c| c.tilt_reduction_vs_cooperative)
            })
            .collect()
    }

    /// The pooled success rate of `s`.
    fn rate(&self, s: Strategy) -> f64 {
        self.cell(s, None).map_or(f64::NAN, |c| c.success_rate)
    }

    /// `k/n (p %)` of `s`, pooled.
    fn rate_text(&self, s: Strategy) -> String {
        self.cell(s, None).map_or_else(
            || "—".to_string(),
            |c| format!("{}/{} ({})", c.successes, c.trials, pct(c.success_rate)),
        )
    }

    /// The pooled median tilt of `s`, deg.
    fn tilt(&self, s: Strategy) -> f64 {
        self.cell(s, None).map_or(f64::NAN, |c| c.tilt_median_deg)
    }

    /// `lo-hi %` of the per-start reductions, then the pooled one with its interval.
    fn reduction_text(&self, s: Strategy) -> String {
        let r = self.reductions(s);
        let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let pooled = self.cell(s, None);
        format!(
            "{:.0}-{:.0} % (all starts {} {})",
            100.0 * lo,
            100.0 * hi,
            pct(pooled.map_or(f64::NAN, |c| c.tilt_reduction_vs_cooperative)),
            ci_pct(pooled.map_or([f64::NAN; 2], |c| c.tilt_reduction_ci))
        )
    }

    /// "proposed lowers the median tilt by ≥ 60 % at every start".
    fn proposed_flatter(&self, paper: &'static str) -> Claim {
        let r = self.reductions(Strategy::Proposed);
        Claim {
            claim: "proposed lowers the median tilt by ≥ 60 % at every start",
            paper,
            ok: !r.is_empty() && r.iter().all(|&x| x >= 0.6),
            ours: self.reduction_text(Strategy::Proposed),
            strategies: &[Strategy::Proposed, Strategy::Cooperative],
        }
    }

    /// "`s`'s success rate is at least `points` above cooperative's".
    fn more_successful(
        &self,
        s: Strategy,
        points: f64,
        claim: &'static str,
        paper: &'static str,
        strategies: &'static [Strategy],
    ) -> Claim {
        let (r, c) = (self.rate(s), self.rate(Strategy::Cooperative));
        Claim {
            claim,
            paper,
            ok: if points > 0.0 { r - c >= points } else { r > c },
            ours: format!(
                "{:+.0} points: {} vs {}",
                100.0 * (r - c),
                self.rate_text(s),
                self.rate_text(Strategy::Cooperative)
            ),
            strategies,
        }
    }
}

/// The checks of MODEL.md §9 "in kind", with our numbers, each in its claim's own direction.
#[must_use]
pub fn checks(e: Experiment, cells: &[CellSummary]) -> Vec<Claim> {
    let n = Numbers { e, cells };
    match e {
        Experiment::Exp1 => exp1_claims(&n),
        Experiment::Exp2 => exp2_claims(&n),
        Experiment::Exp3 => exp3_claims(&n),
        // Sweeps have findings, not the paper's claims.
        Experiment::Comms | Experiment::Waves | Experiment::Sea => Vec::new(),
    }
}

fn exp1_claims(n: &Numbers<'_>) -> Vec<Claim> {
    let strategies = n.e.strategies();
    let each: Vec<String> = strategies
        .iter()
        .map(|&s| format!("{s} {}", n.rate_text(s)))
        .collect();
    vec![
        Claim {
            claim: "every strategy lands 100 %",
            paper: "100 %",
            ok: strategies.iter().all(|&s| n.rate(s) >= 1.0),
            ours: each.join(", "),
            strategies,
        },
        n.proposed_flatter("71-83 %"),
    ]
}

fn exp2_claims(n: &Numbers<'_>) -> Vec<Claim> {
    let mut v = vec![
        n.more_successful(
            Strategy::Proposed,
            0.4,
            "proposed's success rate is ≥ 40 points above cooperative's",
            "+53 points",
            &[Strategy::Proposed, Strategy::Cooperative],
        ),
        n.more_successful(
            Strategy::UavTilt,
            0.0,
            "uav-tilt's success rate is above cooperative's",
            "+17 points",
            &[Strategy::UavTilt, Strategy::Cooperative],
        ),
        n.proposed_flatter("68-89 %"),
    ];
    if let (Some(pc), Some(cc)) = (
        n.cell(Strategy::Proposed, None),
        n.cell(Strategy::Cooperative, None),
    ) {
        v.push(Claim {
            claim: "proposed spends more linear and less rotational kinetic energy",
            paper: "more linear, less rotational",
            ok: pc.mean_linear_energy_j > cc.mean_linear_energy_j
                && pc.mean_rotational_energy_j < cc.mean_rotational_energy_j,
            ours: format!(
                "linear {:.2} vs {:.2} J, rotational {:.4} vs {:.4} J",
                pc.mean_linear_energy_j,
                cc.mean_linear_energy_j,
                pc.mean_rotational_energy_j,
                cc.mean_rotational_energy_j
            ),
            strategies: &[Strategy::Proposed, Strategy::Cooperative],
        });
    }
    v
}

fn exp3_claims(n: &Numbers<'_>) -> Vec<Claim> {
    let (g, c) = (n.rate(Strategy::GpMean), n.rate(Strategy::Cooperative));
    let (gt, ct) = (n.tilt(Strategy::GpMean), n.tilt(Strategy::Cooperative));
    let lowers = Claim {
        claim: "gp-mean lowers the median tilt and raises the success rate",
        paper: "-23 to -32 %, +53 points",
        ok: gt < ct && g > c,
        ours: format!(
            "tilt {gt:.1}° vs {ct:.1}° ({} lower {}), success {} vs {}",
            pct(1.0 - gt / ct),
            ci_pct(
                n.cell(Strategy::GpMean, None)
                    .map_or([f64::NAN; 2], |x| x.tilt_reduction_ci)
            ),
            n.rate_text(Strategy::GpMean),
            n.rate_text(Strategy::Cooperative)
        ),
        strategies: &[Strategy::GpMean, Strategy::Cooperative],
    };
    // The paper: gp-mean-var "can land at a higher tilt" than gp-mean. Reproduced when
    // its median is higher at one start at least (a median tilt that is not a number, no
    // landing there, counts as not higher).
    let medians: Vec<(f64, f64)> = (0..n.e.starts().len())
        .filter_map(|i| {
            let var = n.cell(Strategy::GpMeanVar, Some(i))?.tilt_median_deg;
            let mean = n.cell(Strategy::GpMean, Some(i))?.tilt_median_deg;
            Some((var, mean))
        })
        .collect();
    let higher = medians.iter().filter(|(var, mean)| var > mean).count();
    let per_start: Vec<String> = medians
        .iter()
        .map(|(var, mean)| format!("{var:.1}° vs {mean:.1}°"))
        .collect();
    let var_higher = Claim {
        claim: "gp-mean-var can land at a higher tilt than gp-mean",
        paper: "can be higher",
        ok: higher > 0,
        ours: format!(
            "higher at {higher} of {} starts ({}; over all starts {:.1}° vs {gt:.1}°)",
            medians.len(),
            per_start.join(", "),
            n.tilt(Strategy::GpMeanVar)
        ),
        strategies: &[Strategy::GpMeanVar, Strategy::GpMean],
    };
    vec![lowers, var_higher]
}

/// Why trials failed, in words.
#[must_use]
pub fn outcome_in_words(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "landed and settled",
        Outcome::MissedPad => "missed the pad",
        Outcome::TooFast => "touched down faster than 0.5 m/s (relative to the deck)",
        Outcome::TooSteep => "touched down on a deck steeper than the friction limit",
        Outcome::TimedOut => "never touched down",
        Outcome::GaveUp => "gave up after aborted descents",
        Outcome::Slipped => "slid off while settling (the deck tilted past the friction limit)",
        Outcome::TippedOver => "tipped over while settling",
        Outcome::ThrownOff => "was thrown off while settling",
    }
}

/// `strategy: k of n failed: a too fast, b slid ...` over `records`.
#[must_use]
pub fn failure_breakdown(records: &[&TrialRecord], s: Strategy) -> String {
    let mine: Vec<&&TrialRecord> = records.iter().filter(|r| r.key.strategy == s).collect();
    let failed: Vec<Outcome> = mine
        .iter()
        .filter(|r| !r.result.success)
        .map(|r| r.result.outcome)
        .collect();
    if failed.is_empty() {
        return format!("{s}: all {} landed", mine.len());
    }
    let mut counts: Vec<(Outcome, usize)> = Vec::new();
    for o in failed.iter().copied() {
        match counts.iter_mut().find(|(x, _)| *x == o) {
            Some((_, n)) => *n += 1,
            None => counts.push((o, 1)),
        }
    }
    counts.sort_by_key(|c| std::cmp::Reverse(c.1));
    let parts: Vec<String> = counts
        .iter()
        .map(|(o, n)| format!("{n} {}", outcome_in_words(*o)))
        .collect();
    format!(
        "{s}: {} of {} failed ({})",
        failed.len(),
        mine.len(),
        parts.join("; ")
    )
}

/// The paper | ideal | testbed table of one experiment's claims (a column missing when
/// that preset did not run).
#[must_use]
pub fn claim_table(e: Experiment, by_preset: &[(Preset, Vec<CellSummary>)]) -> String {
    let mut s = String::from("| claim | paper |");
    let mut rule = String::from("| --- | --- |");
    for (p, _) in by_preset {
        let _ = write!(s, " {} |", p.name());
        rule.push_str(" --- |");
    }
    s.push('\n');
    s.push_str(&rule);
    s.push('\n');
    let columns: Vec<Vec<Claim>> = by_preset.iter().map(|(_, c)| checks(e, c)).collect();
    let Some(first) = columns.first() else {
        return String::new();
    };
    for (i, claim) in first.iter().enumerate() {
        let _ = write!(s, "| {} | {} |", claim.claim, claim.paper);
        for col in &columns {
            match col.get(i) {
                Some(c) => {
                    let _ = write!(s, " {} {} |", if c.ok { "✓" } else { "✗" }, c.ours);
                }
                None => s.push_str(" — |"),
            }
        }
        s.push('\n');
    }
    s
}

/// One paragraph per claim: reproduced or not under the testbed, what changed from the
/// ideal simulator, and the physical reason read off the failures.
#[must_use]
pub fn claim_paragraphs(
    e: Experiment,
    ideal: Option<&[CellSummary]>,
    testbed: &[CellSummary],
    testbed_records: &[&TrialRecord],
) -> String {
    let mut md = String::new();
    let ideal_claims = ideal.map(|c| checks(e, c));
    for (i, claim) in checks(e, testbed).iter().enumerate() {
        let verdict = if claim.ok {
            "**Reproduced** under the testbed"
        } else {
            "**Not reproduced** under the testbed"
        };
        let _ = write!(
            md,
            "- *{}* (paper: {}). {verdict}: {}.",
            claim.claim, claim.paper, claim.ours
        );
        if let Some(ic) = ideal_claims.as_ref().and_then(|c| c.get(i)) {
            let _ = write!(
                md,
                " The ideal simulator {}: {}.",
                if ic.ok { "reproduces it" } else { "does not" },
                ic.ours
            );
        }
        let mut why: Vec<String> = Vec::new();
        for &s in claim.strategies {
            let t = Numbers { e, cells: testbed }.tilt(s);
            let ti = ideal.map_or(f64::NAN, |cells| Numbers { e, cells }.tilt(s));
            let tilt = if ti.is_finite() {
                format!("median tilt {ti:.1}° → {t:.1}°")
            } else {
                format!("median tilt {t:.1}°")
            };
            why.push(format!("{}; {tilt}", failure_breakdown(testbed_records, s)));
        }
        let _ = writeln!(md, " Under the testbed: {}.", why.join(". "));
    }
    md.push('\n');
    md.push_str(&physics(e, testbed_records));
    md
}

/// The physical reasons behind the testbed's failures, counted from its records.
fn physics(e: Experiment, records: &[&TrialRecord]) -> String {
    let count = |o: Outcome| records.iter().filter(|r| r.result.outcome == o).count();
    let (slid, fast) = (count(Outcome::Slipped), count(Outcome::TooFast));
    let mut s = String::new();
    if slid > 0 {
        let a = e.wave().amplitude_deg;
        let _ = write!(
            s,
            "Why they slid ({slid} of {} trials): the landing counts only once the vehicle has sat 0.5 s on the moving deck with its motors off, and the deck keeps tilting. At A = {a}°/m the pitch swings with amplitude A(x + 3.5), {:.0}° at x = 1 and {:.0}° at x = −1.5, once a second, so away from the arena's low-amplitude edge the tilt passes the 16.7° friction limit within the settle time whatever the moment of touchdown (a strategy that times its descent alone cannot avoid it). The paper does not say how long its vehicle had to stay, nor what friction its lasercut pad gives; a vehicle that stays put on the real pad (legs caught in its hexagonal cut-outs) would not slide. ",
            records.len(),
            a * 4.5,
            a * 2.0
        );
    }
    if fast > 0 {
        let _ = write!(
            s,
            "Why they were too fast ({fast} of {} trials): the MPC plans on a model without delay, and the testbed's loop has about 45 ms of it (the motors' 30 ms lag, the radio's 4-8 ms, motion capture's 7-9 ms), enough to make the final descent overshoot the speed it planned; the speed that counts is along the deck's normal, relative to the moving contact point. With any one of the three delays switched off no calm-wave touchdown was too fast (docs/DECISIONS.md, \"What each effect does\"). ",
            records.len()
        );
    }
    if !s.is_empty() {
        s.push_str("Every parameter and its source: docs/DECISIONS.md, \"The realism model: parameters and sources\".\n");
    }
    s
}

/// Where the ideal simulator's numbers differ from the paper's, by how much, and why.
#[must_use]
pub fn differences(e: Experiment, cells: &[CellSummary]) -> Vec<String> {
    let n = Numbers { e, cells };
    let reductions = n.reductions(Strategy::Proposed);
    let lo = reductions.iter().copied().fold(f64::INFINITY, f64::min) * 100.0;
    let hi = reductions.iter().copied().fold(f64::NEG_INFINITY, f64::max) * 100.0;
    let rate = |s: Strategy| n.rate(s);
    let tilt = |s: Strategy| n.tilt(s);
    let simulator = "the ideal simulator (MODEL.md §8) has none of the testbed's departures from \
        the models: the pad follows the wave command with only its clamp, 0.5° quantum and \
        135°/s rate limit, the vehicles have no tracking error beyond MODEL.md §8's feedback \
        noise, and a touchdown is judged at the instant of contact (the testbed column adds \
        servo lag and backlash, motion-capture and radio latency, actuator lag, thrust \
        error, gusts, ground effect and the settle on the moving deck)";
    match e {
        Experiment::Exp1 => vec![format!(
            "Tilt reduction {lo:.0}-{hi:.0} % against the paper's 71-83 % ({:+.0} to {:+.0} \
             points). Proposed lands at the pad's quantum (median {:.1}°, cooperative \
             {:.1}°): {simulator}.",
            lo - 71.0,
            hi - 83.0,
            tilt(Strategy::Proposed),
            tilt(Strategy::Cooperative),
        )],
        Experiment::Exp2 => {
            let (p, c, u) = (
                rate(Strategy::Proposed),
                rate(Strategy::Cooperative),
                rate(Strategy::UavTilt),
            );
            vec![
                format!(
                    "Success-rate gain of proposed over cooperative {:+.0} points against the \
                     paper's +53 ({:+.0}); tilt reduction {lo:.0}-{hi:.0} % against 68-89 %.",
                    100.0 * (p - c),
                    100.0 * (p - c) - 53.0
                ),
                format!(
                    "uav-tilt gains {:+.0} points against the paper's +17 ({:+.0}): its gate \
                     reads the exact wave map here (the oracle), and {simulator}.",
                    100.0 * (u - c),
                    100.0 * (u - c) - 17.0
                ),
            ]
        }
        Experiment::Exp3 => {
            let (g, c) = (rate(Strategy::GpMean), rate(Strategy::Cooperative));
            let red = 100.0 * (1.0 - tilt(Strategy::GpMean) / tilt(Strategy::Cooperative));
            vec![format!(
                "gp-mean lowers the median tilt by {red:.0} % against the paper's 23-32 % \
                 ({:+.0} points) and raises success by {:+.0} points against +53. As in the \
                 paper the GP is learned from 50 LHS samples of the Experiment 2 wave model \
                 (here with 0.5° noise; `dmpc-cli train-gp` prints its held-out RMSE), and \
                 in the ideal simulator that model is exactly the wave the pad follows, so \
                 the learned map is close to the truth; under the testbed the servos put the \
                 pad behind the wave, a real model error. Besides, {simulator}.",
                red - 32.0,
                100.0 * (g - c)
            )]
        }
        Experiment::Comms | Experiment::Waves | Experiment::Sea => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cell with the numbers the checks read (the rest NaN).
    fn cell(strategy: Strategy, start: Option<usize>, rate: f64, tilt_deg: f64) -> CellSummary {
        CellSummary {
            strategy,
            point: 0,
            start,
            trials: 10,
            successes: (10.0 * rate) as usize,
            success_rate: rate,
            tilt_median_deg: tilt_deg,
            tilt_q1_deg: f64::NAN,
            tilt_q3_deg: f64::NAN,
            tilt_reduction_vs_cooperative: f64::NAN,
            touchdown_time_median_secs: f64::NAN,
            messages_dropped_fraction: f64::NAN,
            mean_linear_energy_j: f64::NAN,
            mean_rotational_energy_j: f64::NAN,
            multirotor_solve_median_us: f64::NAN,
            multirotor_solve_p95_us: f64::NAN,
            platform_solve_median_us: f64::NAN,
            platform_solve_p95_us: f64::NAN,
            tilt_median_ci_deg: [f64::NAN; 2],
            tilt_reduction_ci: [f64::NAN; 2],
        }
    }

    /// Experiment 3's cells: cooperative at 10°, 50 %; gp-mean at `mean_deg` per start and
    /// 90 %; gp-mean-var at `var_deg` per start.
    fn exp3(mean_deg: [f64; 3], var_deg: [f64; 3]) -> Vec<CellSummary> {
        let mut cells = Vec::new();
        for (s, tilts, rate) in [
            (Strategy::Cooperative, [10.0; 3], 0.5),
            (Strategy::GpMean, mean_deg, 0.9),
            (Strategy::GpMeanVar, var_deg, 0.9),
        ] {
            for (i, &t) in tilts.iter().enumerate() {
                cells.push(cell(s, Some(i), rate, t));
            }
            let mut all = tilts.to_vec();
            all.sort_by(f64::total_cmp);
            cells.push(cell(s, None, rate, all[1]));
        }
        cells
    }

    fn gp_mean_var_mark(cells: &[CellSummary]) -> (bool, String) {
        checks(Experiment::Exp3, cells)
            .into_iter()
            .find(|c| c.claim.starts_with("gp-mean-var"))
            .map(|c| (c.ok, c.ours))
            .unwrap()
    }

    #[test]
    fn gp_mean_var_higher_tilt_is_ticked_only_when_the_numbers_say_so() {
        // Lower at every start (the case a constant ✓ had ticked): ✗, with the numbers.
        let (ok, text) = gp_mean_var_mark(&exp3([4.6, 4.0, 5.0], [3.0, 2.5, 3.5]));
        assert!(!ok, "{text}");
        assert!(text.contains("at 0 of 3 starts"), "{text}");
        assert!(text.contains("3.0° vs 4.6°"), "{text}");
        // Higher at one start: reproduced.
        let (ok, text) = gp_mean_var_mark(&exp3([4.6, 4.0, 5.0], [3.0, 4.5, 3.5]));
        assert!(ok, "{text}");
        assert!(text.contains("at 1 of 3 starts"), "{text}");
        // Equal is not higher; no landing (NaN) is not higher.
        let (ok, text) = gp_mean_var_mark(&exp3([4.0, 4.0, 5.0], [4.0, f64::NAN, 3.5]));
        assert!(!ok, "{text}");
    }

    #[test]
    fn the_summary_table_gives_each_success_rate_its_wilson_interval() {
        let cells = [
            cell(Strategy::Proposed, None, 1.0, 1.5),
            cell(Strategy::Cooperative, Some(0), 0.5, 10.0),
        ];
        let table = crate::summary::summary_table(Experiment::Exp2, &cells);
        // 10/10: from 10/(10 + z²) = 0.7225; 5/10: 0.2366-0.7634 (Newcombe's score method).
        assert!(table.contains("| 10/10 [72, 100 %] |"), "{table}");
        assert!(table.contains("| 5/10 [24, 76 %] |"), "{table}");
    }

    #[test]
    fn gp_mean_lowers_the_tilt_is_ticked_in_its_own_direction() {
        let ok = |cells: &[CellSummary]| checks(Experiment::Exp3, cells)[0].ok;
        assert!(ok(&exp3([4.0; 3], [3.0; 3])));
        // Steeper than cooperative: not reproduced.
        assert!(!ok(&exp3([12.0; 3], [3.0; 3])));
    }

    #[test]
    fn the_three_column_table_marks_each_preset_by_its_own_numbers() {
        // Ideal: gp-mean lower and more successful (✓); testbed: steeper (✗).
        let ideal = exp3([4.0; 3], [5.0; 3]);
        let testbed = exp3([12.0; 3], [3.0; 3]);
        let table = claim_table(
            Experiment::Exp3,
            &[
                (Preset::Ideal, ideal.clone()),
                (Preset::Testbed, testbed.clone()),
            ],
        );
        let row = table
            .lines()
            .find(|l| l.starts_with("| gp-mean lowers"))
            .unwrap();
        let cols: Vec<&str> = row.split(" | ").collect();
        assert!(cols[2].starts_with("✓ tilt 4.0° vs 10.0°"), "{row}");
        assert!(cols[3].starts_with("✗ tilt 12.0° vs 10.0°"), "{row}");
        assert!(
            table.starts_with("| claim | paper | ideal | testbed |"),
            "{table}"
        );
        let paragraphs = claim_paragraphs(Experiment::Exp3, Some(&ideal), &testbed, &[]);
        let first = paragraphs.lines().next().unwrap();
        assert!(
            first.contains("**Not reproduced** under the testbed"),
            "{first}"
        );
        assert!(
            first.contains("The ideal simulator reproduces it"),
            "{first}"
        );
        assert!(first.contains("median tilt 4.0° → 12.0°"), "{first}");
    }

    #[test]
    fn failures_are_counted_by_their_cause() {
        use dmpc::experiment::TrialKey;
        let record = |trial: usize, outcome: Outcome| {
            let mut result = dmpc::run_trial(
                &dmpc::TrialConfig {
                    time_limit_secs: 0.01,
                    ..dmpc::TrialConfig::default()
                },
                &dmpc::MapChoice::Oracle,
                &mut dmpc::sim::NoObserver,
            )
            .unwrap();
            result.outcome = outcome;
            result.success = outcome == Outcome::Success;
            TrialRecord {
                key: TrialKey {
                    experiment: Experiment::Exp2,
                    strategy: Strategy::UavTilt,
                    point: 0,
                    start: 0,
                    trial,
                    realism: Preset::Testbed,
                },
                result,
                fingerprint: None,
                version: None,
            }
        };
        let rs = [
            record(0, Outcome::Slipped),
            record(1, Outcome::Slipped),
            record(2, Outcome::TooFast),
            record(3, Outcome::Success),
        ];
        let refs: Vec<&TrialRecord> = rs.iter().collect();
        let text = failure_breakdown(&refs, Strategy::UavTilt);
        assert_eq!(
            text,
            "uav-tilt: 3 of 4 failed (2 slid off while settling (the deck tilted past the friction limit); 1 touched down faster than 0.5 m/s (relative to the deck))"
        );
        assert!(physics(Experiment::Exp2, &refs).contains("Why they slid (2 of 4 trials)"));
    }

    /// Cells of Exp 1 or 2: per strategy a success rate and a tilt at every start and
    /// pooled, reductions against cooperative filled in, energies as given.
    fn cells_of(e: Experiment, rows: &[(Strategy, f64, f64, [f64; 2])]) -> Vec<CellSummary> {
        let coop_tilt = rows
            .iter()
            .find(|r| r.0 == Strategy::Cooperative)
            .map_or(f64::NAN, |r| r.2);
        let mut cells = Vec::new();
        for &(s, rate, tilt, [lin, rot]) in rows {
            for start in (0..e.starts().len()).map(Some).chain([None]) {
                let mut c = cell(s, start, rate, tilt);
                c.tilt_reduction_vs_cooperative = 1.0 - tilt / coop_tilt;
                c.mean_linear_energy_j = lin;
                c.mean_rotational_energy_j = rot;
                cells.push(c);
            }
        }
        cells
    }

    fn marks(e: Experiment, cells: &[CellSummary]) -> Vec<bool> {
        checks(e, cells).iter().map(|c| c.ok).collect()
    }

    #[test]
    fn every_claim_of_experiments_1_and_2_is_marked_in_its_own_direction() {
        let e = Experiment::Exp1;
        let all_land = [
            (Strategy::Cooperative, 1.0, 10.0, [1.0, 0.01]),
            (Strategy::UavTilt, 1.0, 5.0, [1.0, 0.01]),
            (Strategy::UsvTilt, 1.0, 5.0, [1.0, 0.01]),
            (Strategy::Proposed, 1.0, 2.0, [2.0, 0.001]),
        ];
        assert_eq!(marks(e, &cells_of(e, &all_land)), [true, true]);
        // One strategy at 90 %, and proposed only 50 % flatter: both ✗.
        let mut worse = all_land;
        worse[1].1 = 0.9;
        worse[3].2 = 5.0;
        assert_eq!(marks(e, &cells_of(e, &worse)), [false, false]);

        let e = Experiment::Exp2;
        let paper_like = [
            (Strategy::Cooperative, 0.2, 20.0, [1.0, 0.01]),
            (Strategy::UavTilt, 0.4, 10.0, [1.0, 0.01]),
            (Strategy::UsvTilt, 0.6, 8.0, [3.0, 0.005]),
            (Strategy::Proposed, 0.8, 3.0, [3.0, 0.002]),
        ];
        // +60 points, uav-tilt above, 85 % flatter, more linear and less rotational KE.
        assert_eq!(
            marks(e, &cells_of(e, &paper_like)),
            [true, true, true, true]
        );
        let mut against = paper_like;
        against[3].1 = 0.5; // +30 points only
        against[1].1 = 0.2; // uav-tilt no better
        against[3].2 = 12.0; // 40 % flatter only
        against[3].3 = [0.5, 0.002]; // less linear KE
        assert_eq!(
            marks(e, &cells_of(e, &against)),
            [false, false, false, false]
        );
        // A number that is not one (no landing) never ticks a claim.
        let mut none = paper_like;
        none[3].2 = f64::NAN;
        assert!(!marks(e, &cells_of(e, &none))[2]);
    }
}
