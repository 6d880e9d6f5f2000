//! The `sea` experiment's own part of REPORT.md: per sea state and strategy,
//! how the trials ended, the touchdown tilt, the touchdown speed relative to the heaving
//! deck, and the wait from "landing allowed" to touchdown; then, from those numbers, which
//! strategy works in which sea and why (or that none does).

use std::fmt::Write as _;

use dmpc::experiment::{Experiment, TrialRecord};
use dmpc::stats::median;
use dmpc::{Outcome, Strategy};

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
        tilt_median_deg: median(touched.iter().map(|r| r.result.touchdown_tilt_deg)),
        speed_median_m_s: median(touched.iter().map(|r| r.result.touchdown_speed_m_s)),
        wait_median_secs: median(
            touched
                .iter()
                .map(|r| r.result.touchdown_time_secs - r.result.landing_allowed_secs),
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
        if let Some(finding) = sea_finding(&label, &top) {
            let _ = writeln!(md, "{finding}");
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

/// What one sea's best strategies (`top`: those with the most landings, all with the same
/// count) say: that they land in most trials, or that no strategy does and which came
/// closest. `None` without strategies.
fn sea_finding(label: &str, top: &[(Strategy, SeaCell)]) -> Option<String> {
    let (_, first) = top.first()?;
    let names: Vec<String> = top
        .iter()
        .map(|(s, c)| {
            format!(
                "{s} (median tilt {:.1}°, speed {:.2} m/s)",
                c.tilt_median_deg, c.speed_median_m_s
            )
        })
        .collect();
    let verdict = if 2 * first.successes > first.trials {
        "most landings"
    } else {
        "no strategy lands in most trials; the best"
    };
    Some(format!(
        "- {label}: {verdict} ({}/{}): {}.",
        first.successes,
        first.trials,
        names.join(", ")
    ))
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

/// How far ahead the forecast figure's forecasts run, s.
const FORECAST_HORIZON_SECS: f64 = 2.0;
/// The figure's forecast origins, s of trial time.
const FORECAST_ORIGINS_SECS: [f64; 4] = [0.0, 3.0, 6.0, 9.0];
/// Origins of the hindcast behind the caption's numbers (every 7.3 s from the trial's
/// start: not a multiple of the peak period).
const COVERAGE_ORIGINS: usize = 40;

/// The deck-motion predictor against the deck it forecasts, in the experiment's roughest
/// sea (trial 0 at the first start, the vessel at rest there): the deck's roll, pitch and
/// heave, and from four origins the predictor's 2 s forecasts with their ±2σ bands, each
/// made from the noisy measurements of the 30 s before it. Returns the file stem and a
/// caption whose numbers (how often the truth is inside the band, the pitch forecast's rms
/// error up to 0.5 s and at 2 s ahead) come from a hindcast at 40 origins.
///
/// # Errors
/// A deck or predictor that cannot be built, or a failed drawing.
pub fn forecast_figure(
    dir: &std::path::Path,
    preset: dmpc::realism::Preset,
    base: &dmpc::TrialConfig,
) -> anyhow::Result<(String, String)> {
    use dmpc::sea::hindcast::{MeasurementNoise, hindcast, mean_coverage, pooled_rms};
    let e = Experiment::Sea;
    let point = e.conditions().len() - 1;
    let key = dmpc::experiment::TrialKey {
        experiment: e,
        strategy: Strategy::Predictor,
        point,
        start: 0,
        trial: 0,
        realism: preset,
    };
    let config = key.config(base);
    let Some(sea) = config.sea.as_ref() else {
        anyhow::bail!("the sea experiment's configuration has no [sea] table");
    };
    let seeds = dmpc::sim::TrialSeeds::of(&config);
    let deck = dmpc::sea::Deck::build(sea, seeds.sea)?;
    let pose = dmpc::sea::VesselPose::at_rest(config.platform.start);
    let t0 = seeds.wave_offset_secs;
    let noise = MeasurementNoise {
        angle_rad: config.sensing.tilt_noise_deg.to_radians(),
        heave_m: sea.heave_noise_m,
    };
    let origins: Vec<f64> = FORECAST_ORIGINS_SECS.iter().map(|o| t0 + o).collect();
    let runs = hindcast(
        &deck,
        &pose,
        &sea.predictor,
        noise,
        &origins,
        FORECAST_HORIZON_SECS,
        seeds.sea ^ 0x00f0_1ca5,
    )?;
    let many: Vec<f64> = (0..COVERAGE_ORIGINS).map(|k| t0 + 7.3 * k as f64).collect();
    let check = hindcast(
        &deck,
        &pose,
        &sea.predictor,
        noise,
        &many,
        FORECAST_HORIZON_SECS,
        seeds.sea ^ 0x0c0f_e4a6,
    )?;
    let cover = mean_coverage(&check, 2.0);
    let steps = check.first().map_or(0, |r| r.forecasts.len());
    let short = 0..(5.min(steps));
    let last = steps.saturating_sub(1)..steps;
    // The pitch forecast's pooled rms error and the deck's rms over those steps, deg.
    let pitch_err = |leads: std::ops::Range<usize>| {
        (
            pooled_rms(&check, leads.clone(), |r, k| {
                r.forecasts[k].pitch_rad.mean - r.truth[k].pitch_rad
            })
            .to_degrees(),
            pooled_rms(&check, leads, |r, k| r.truth[k].pitch_rad).to_degrees(),
        )
    };
    let (short_err, short_rms) = pitch_err(short);
    let (long_err, long_rms) = pitch_err(last);
    let label = e.conditions()[point].label();
    let stem = format!("{}-forecast", crate::summary::stem(e, preset));
    // The vessel is at rest: its RAOs are computed once.
    let mut cache = dmpc::sea::deck::RaoCache::default();
    let truth: Vec<(f64, dmpc::sea::DeckMotion)> = (0..=650)
        .map(|k| {
            let t = -1.0 + 0.02 * f64::from(k);
            (t, deck.motion_cached(&mut cache, &pose, t0 + t))
        })
        .collect();
    crate::figure::render(
        dir,
        &stem,
        (1000, 800),
        &ForecastFigure {
            title: format!("{stem}: the deck-motion predictor's 2 s forecasts, {label}"),
            t0,
            truth,
            runs: &runs,
        },
    )?;
    let caption = format!(
        "The deck's roll, pitch and heave at the pad (black) in the roughest sea ({label}, trial 0, the vessel at rest at the first start), and the predictor's 2 s forecasts from four origins (mean and ±2σ band), each from the noisy measurements of the 30 s before it. Over 40 origins the truth lies inside the ±2σ band at {:.0} % (roll), {:.0} % (pitch) and {:.0} % (heave) of the forecast times (95 % claimed). Up to 0.5 s ahead the pitch forecast's rms error is {:.2}° against the deck's {:.2}° rms; 2 s ahead it is {:.2}° against {:.2}°{}.",
        100.0 * cover[0],
        100.0 * cover[1],
        100.0 * cover[2],
        short_err,
        short_rms,
        long_err,
        long_rms,
        if long_err > 0.8 * long_rms {
            ": there the forecast is little better than the long-run mean, and its band says so"
        } else {
            ""
        }
    );
    Ok((stem, caption))
}

/// [`forecast_figure`]'s drawing: three panels (roll, pitch, heave) against trial time.
struct ForecastFigure<'a> {
    title: String,
    /// The wave clock at the trial's start, s (subtracted from the forecasts' times).
    t0: f64,
    truth: Vec<(f64, dmpc::sea::DeckMotion)>,
    runs: &'a [dmpc::sea::hindcast::HindcastRun],
}

impl crate::figure::Figure for ForecastFigure<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &crate::figure::Area<'_, DB>,
    ) -> anyhow::Result<()> {
        use crate::figure::{draw_legend, err};
        use dmpc::sea::DeckMotion;
        use dmpc::sea::predictor::{DeckForecast, Forecast};
        use plotters::prelude::*;
        let root = root.titled(&self.title, ("sans-serif", 20)).map_err(err)?;
        let panels = root.split_evenly((3, 1));
        let style = crate::figure::colour(Strategy::Predictor);
        type Channel = (
            &'static str,
            f64,
            fn(&DeckMotion) -> f64,
            fn(&DeckForecast) -> Forecast,
        );
        let channels: [Channel; 3] = [
            (
                "roll β (deg)",
                180.0 / std::f64::consts::PI,
                |m| m.roll_rad,
                |f| f.roll_rad,
            ),
            (
                "pitch α (deg)",
                180.0 / std::f64::consts::PI,
                |m| m.pitch_rad,
                |f| f.pitch_rad,
            ),
            ("heave (m)", 1.0, |m| m.heave_m, |f| f.heave_m),
        ];
        let t_hi = self.truth.last().map_or(1.0, |p| p.0);
        for (area, (desc, scale, truth_of, forecast_of)) in panels.iter().zip(channels) {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for (_, m) in &self.truth {
                lo = lo.min(scale * truth_of(m));
                hi = hi.max(scale * truth_of(m));
            }
            for r in self.runs {
                for f in &r.forecasts {
                    let g = forecast_of(f);
                    lo = lo.min(scale * (g.mean - 2.0 * g.std_dev()));
                    hi = hi.max(scale * (g.mean + 2.0 * g.std_dev()));
                }
            }
            let margin = 0.05 * (hi - lo).max(1e-6);
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .build_cartesian_2d(self.truth[0].0..t_hi, (lo - margin)..(hi + margin))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("trial time (s)")
                .y_desc(desc)
                .draw()
                .map_err(err)?;
            for (k, r) in self.runs.iter().enumerate() {
                let t = |f: &DeckForecast| f.t_secs - self.t0;
                let upper = r.forecasts.iter().map(|f| {
                    (
                        t(f),
                        scale * (forecast_of(f).mean + 2.0 * forecast_of(f).std_dev()),
                    )
                });
                let lower = r.forecasts.iter().rev().map(|f| {
                    (
                        t(f),
                        scale * (forecast_of(f).mean - 2.0 * forecast_of(f).std_dev()),
                    )
                });
                let band: Vec<(f64, f64)> = upper.chain(lower).collect();
                let series = chart
                    .draw_series(std::iter::once(Polygon::new(band, style.mix(0.2).filled())))
                    .map_err(err)?;
                if k == 0 {
                    series.label("forecast ±2σ").legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], style.mix(0.2).filled())
                    });
                }
                let mean = r
                    .forecasts
                    .iter()
                    .map(|f| (t(f), scale * forecast_of(f).mean));
                let series = chart
                    .draw_series(LineSeries::new(mean, style.stroke_width(2)))
                    .map_err(err)?;
                if k == 0 {
                    series.label("forecast mean").legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 14, y)], style.stroke_width(2))
                    });
                }
            }
            chart
                .draw_series(LineSeries::new(
                    self.truth.iter().map(|(t, m)| (*t, scale * truth_of(m))),
                    BLACK.stroke_width(1),
                ))
                .map_err(err)?
                .label("the deck")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], BLACK));
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{SeaCell, failure_finding, sea_finding};
    use dmpc::Strategy;

    fn landed(successes: usize, trials: usize) -> SeaCell {
        SeaCell {
            trials,
            successes,
            tilt_median_deg: 2.71,
            speed_median_m_s: 0.224,
            ..SeaCell::default()
        }
    }

    #[test]
    fn a_sea_where_no_strategy_lands_in_most_trials_is_said_so() {
        let most = sea_finding(
            "H_s 0.3 m",
            &[
                (Strategy::Predictor, landed(6, 9)),
                (Strategy::Proposed, landed(6, 9)),
            ],
        );
        assert_eq!(
            most.as_deref(),
            Some(
                "- H_s 0.3 m: most landings (6/9): predictor (median tilt 2.7°, speed 0.22 m/s), proposed (median tilt 2.7°, speed 0.22 m/s)."
            )
        );
        // Half is not most: 4 of 8 is a sea where none works.
        let none = sea_finding("H_s 1.0 m", &[(Strategy::Predictor, landed(4, 8))]);
        assert_eq!(
            none.as_deref(),
            Some(
                "- H_s 1.0 m: no strategy lands in most trials; the best (4/8): predictor (median tilt 2.7°, speed 0.22 m/s)."
            )
        );
        assert_eq!(sea_finding("H_s 0.1 m", &[]), None);
    }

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
