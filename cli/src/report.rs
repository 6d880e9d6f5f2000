//! Figures (plotters, PNG and SVG, with a shipped font: no system fonts needed) and the
//! generated REPORT.md of an experiment run.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use dmpc::experiment::{CellSummary, Experiment, TrialKey, TrialRecord};
use dmpc::realism::Preset;

use crate::claims;
use dmpc::sim::{Sample, Trace};
use dmpc::{MapChoice, Strategy, TrialConfig, run_trial};
use plotters::prelude::*;

use crate::figure::{Area, Figure, colour, draw_legend, err, render};

fn start_label(p: [f64; 2]) -> String {
    format!("({}, {})", p[0], p[1])
}

/// Touchdown tilt per strategy (boxes) and start (groups): the paper's box plots.
struct TiltBoxes<'a> {
    e: Experiment,
    title: String,
    records: &'a [&'a TrialRecord],
}

/// A box plot's numbers (Tukey): the quartiles, whiskers at the most extreme data within
/// 1.5 IQR of the box, and the data beyond them as outliers.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    /// Lower quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Upper quartile.
    pub q3: f64,
    /// The lower whisker: the smallest datum ≥ `q1 − 1.5 IQR`.
    pub low: f64,
    /// The upper whisker: the largest datum ≤ `q3 + 1.5 IQR`.
    pub high: f64,
    /// The data outside the whiskers.
    pub outliers: Vec<f64>,
}

impl BoxStats {
    /// The box of the finite values of `v` (`None` if there are none).
    #[must_use]
    pub fn of(v: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p| dmpc::stats::quantile(&v, p);
        let (q1, median, q3) = (q(0.25), q(0.5), q(0.75));
        let iqr = q3 - q1;
        let (lo_fence, hi_fence) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let inside = || {
            v.iter()
                .copied()
                .filter(|&x| x >= lo_fence && x <= hi_fence)
        };
        Some(Self {
            q1,
            median,
            q3,
            low: inside().fold(f64::INFINITY, f64::min),
            high: inside().fold(f64::NEG_INFINITY, f64::max),
            outliers: v
                .iter()
                .copied()
                .filter(|&x| x < lo_fence || x > hi_fence)
                .collect(),
        })
    }
}

impl Figure for TiltBoxes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()> {
        let labels: Vec<String> = self.e.starts().iter().map(|&p| start_label(p)).collect();
        let strategies = self.e.strategies();
        let max = self
            .records
            .iter()
            .map(|r| r.result.touchdown_tilt_deg)
            .filter(|t| t.is_finite())
            .fold(5.0_f64, f64::max);
        let n_starts = labels.len();
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{}: touchdown tilt per start and strategy", self.title),
                ("sans-serif", 22),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.5..n_starts as f64 - 0.5, 0.0..max * 1.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("platform start (m)")
            .y_desc("touchdown tilt (deg)")
            .x_labels(n_starts)
            .x_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .disable_x_mesh()
            .light_line_style(WHITE)
            .draw()
            .map_err(err)?;
        let n = strategies.len() as f64;
        let slot = 0.8 / n.max(1.0);
        for (i, &s) in strategies.iter().enumerate() {
            let style = colour(s);
            let centre = |j: usize| j as f64 - 0.4 + slot * (i as f64 + 0.5);
            let half = 0.35 * slot;
            let mut boxes = Vec::new();
            for j in 0..n_starts {
                let v: Vec<f64> = self
                    .records
                    .iter()
                    .filter(|r| r.key.strategy == s && r.key.start == j)
                    .map(|r| r.result.touchdown_tilt_deg)
                    .collect();
                if let Some(b) = BoxStats::of(&v) {
                    boxes.push((centre(j), b));
                }
            }
            for (x, b) in &boxes {
                chart
                    .draw_series([
                        Rectangle::new(
                            [(x - half, b.q1), (x + half, b.q3)],
                            style.mix(0.25).filled(),
                        ),
                        Rectangle::new([(x - half, b.q1), (x + half, b.q3)], style.stroke_width(1)),
                    ])
                    .map_err(err)?;
                chart
                    .draw_series([
                        PathElement::new(
                            vec![(x - half, b.median), (x + half, b.median)],
                            style.stroke_width(3),
                        ),
                        PathElement::new(vec![(*x, b.q3), (*x, b.high)], style.stroke_width(1)),
                        PathElement::new(vec![(*x, b.q1), (*x, b.low)], style.stroke_width(1)),
                        PathElement::new(
                            vec![(x - 0.5 * half, b.high), (x + 0.5 * half, b.high)],
                            style.stroke_width(1),
                        ),
                        PathElement::new(
                            vec![(x - 0.5 * half, b.low), (x + 0.5 * half, b.low)],
                            style.stroke_width(1),
                        ),
                    ])
                    .map_err(err)?;
                chart
                    .draw_series(
                        b.outliers
                            .iter()
                            .map(|&y| Circle::new((*x, y), 3, style.stroke_width(1))),
                    )
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(err)?
                .label(strategy_in_words(s))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], style.filled())
                });
        }
        // The friction limit (tan φ = 0.3).
        let limit = 0.3f64.atan().to_degrees();
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(-0.5, limit), (n_starts as f64 - 0.5, limit)],
                BLACK.mix(0.4),
            )))
            .map_err(err)?
            .label("friction limit 16.7° (tan φ = μ_s = 0.3)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BLACK.mix(0.4)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}

/// A strategy in words, for legends (the code name first, as in the tables).
fn strategy_in_words(s: Strategy) -> &'static str {
    match s {
        Strategy::Cooperative => "cooperative (consensus only)",
        Strategy::UavTilt => "uav-tilt (descent timed by the map)",
        Strategy::UsvTilt => "usv-tilt (platform seeks low tilt)",
        Strategy::Proposed => "proposed (both)",
        Strategy::GpMean => "gp-mean (both, GP mean)",
        Strategy::GpMeanVar => "gp-mean-var (both, GP mean and variance)",
        Strategy::Predictor => "predictor (both, deck-motion forecast)",
    }
}

/// Scatter of one pair of a record's values per strategy, failures marked ×.
struct Scatter<'a> {
    title: String,
    x_desc: &'static str,
    y_desc: &'static str,
    x_range: std::ops::Range<f64>,
    y_range: std::ops::Range<f64>,
    square: Option<f64>,
    /// A dashed box `[lo, hi]` (the GP's training data), labelled.
    data_box: Option<([f64; 2], [f64; 2])>,
    records: &'a [&'a TrialRecord],
    strategies: &'a [Strategy],
    value: fn(&TrialRecord) -> (f64, f64),
}

impl Figure for Scatter<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()> {
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(self.x_range.clone(), self.y_range.clone())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(self.x_desc)
            .y_desc(self.y_desc)
            .draw()
            .map_err(err)?;
        if let Some(h) = self.square {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)],
                    BLACK.mix(0.5),
                )))
                .map_err(err)?;
        }
        if let Some((lo, hi)) = self.data_box {
            let corners = [
                (lo[0], lo[1]),
                (hi[0], lo[1]),
                (hi[0], hi[1]),
                (lo[0], hi[1]),
                (lo[0], lo[1]),
            ];
            // Dashed: each edge in 12 pieces, every other one drawn.
            let dashes = corners.windows(2).flat_map(|w| {
                let ((x0, y0), (x1, y1)) = (w[0], w[1]);
                (0..12).step_by(2).map(move |k| {
                    let at = |f: f64| (x0 + f * (x1 - x0), y0 + f * (y1 - y0));
                    vec![at(f64::from(k) / 12.0), at(f64::from(k + 1) / 12.0)]
                })
            });
            chart
                .draw_series(
                    dashes.map(|d| PathElement::new(d, RGBColor(44, 160, 44).stroke_width(2))),
                )
                .map_err(err)?
                .label("the GP's training data (50 LHS points)")
                .legend(|(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 12, y)],
                        RGBColor(44, 160, 44).stroke_width(2),
                    )
                });
        }
        let n = self.strategies.len();
        for (k, &s) in self.strategies.iter().enumerate() {
            let style = colour(s);
            // Concentric sizes, half transparent: markers on the same spot stay visible.
            let radius = 3 + 2 * (n - 1 - k) as i32;
            let pts: Vec<(f64, f64, bool)> = self
                .records
                .iter()
                .filter(|r| r.key.strategy == s)
                .map(|r| {
                    let (x, y) = (self.value)(r);
                    (x, y, r.result.success)
                })
                .filter(|(x, y, _)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.2)
                        .map(|&(x, y, _)| Circle::new((x, y), radius, style.mix(0.55).filled())),
                )
                .map_err(err)?
                .label(strategy_in_words(s))
                .legend(move |(x, y)| Circle::new((x + 5, y), 4, style.filled()));
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| !p.2)
                        .map(|&(x, y, _)| Cross::new((x, y), radius + 1, style.stroke_width(2))),
                )
                .map_err(err)?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}

/// Height above the deck and tilt against time for a few trials.
struct TimeSeries<'a> {
    title: String,
    traces: &'a [(String, Strategy, Vec<Sample>)],
}

impl Figure for TimeSeries<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()> {
        let root = root.titled(&self.title, ("sans-serif", 22)).map_err(err)?;
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
        let t_end = self
            .traces
            .iter()
            .flat_map(|(_, _, s)| s.last().map(|x| x.t_secs))
            .fold(1.0_f64, f64::max);
        for (area, is_height) in [(&top, true), (&bottom, false)] {
            // The axes hold every sample (the height from the start to the touchdown).
            let values = || {
                self.traces.iter().flat_map(|(_, _, s)| {
                    s.iter().map(|x| {
                        if is_height {
                            x.height_above_deck_m
                        } else {
                            x.tilt_deg
                        }
                    })
                })
            };
            let top = values().filter(|v| v.is_finite()).fold(0.0_f64, f64::max);
            let bottom = values().filter(|v| v.is_finite()).fold(0.0_f64, f64::min);
            let (lo, hi, desc) = if is_height {
                (
                    bottom.min(0.0) - 0.05,
                    top * 1.05 + 0.05,
                    "feet above the deck (m)",
                )
            } else {
                (0.0, top.max(5.0) * 1.1, "pad tilt (deg)")
            };
            let mut chart = ChartBuilder::on(area)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_end, lo..hi)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("time (s)")
                .y_desc(desc)
                .draw()
                .map_err(err)?;
            for (label, s, samples) in self.traces {
                let style = colour(*s);
                let pts = samples.iter().map(|x| {
                    (
                        x.t_secs,
                        if is_height {
                            x.height_above_deck_m
                        } else {
                            x.tilt_deg
                        },
                    )
                });
                chart
                    .draw_series(LineSeries::new(pts, style.stroke_width(2)))
                    .map_err(err)?
                    .label(label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 14, y)], style.stroke_width(2))
                    });
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// One sweep axis against its conditions: success rate, touchdown tilt (median, IQR bars)
/// and touchdown time (median), a line per strategy.
struct SweepChart<'a> {
    title: String,
    axis: &'static str,
    /// The condition indices on this axis, with their display values.
    points: Vec<(usize, f64)>,
    cells: &'a [CellSummary],
    strategies: &'a [Strategy],
}

impl Figure for SweepChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()> {
        let root = root.titled(&self.title, ("sans-serif", 22)).map_err(err)?;
        let panels = root.split_evenly((3, 1));
        let x_lo = self
            .points
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min);
        let x_hi = self
            .points
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max);
        let pad = 0.04 * (x_hi - x_lo).max(1e-9);
        let x_range = (x_lo - pad)..(x_hi + pad);
        let max_of = |f: fn(&CellSummary) -> f64| {
            self.cells
                .iter()
                .map(f)
                .filter(|v| v.is_finite())
                .fold(0.0_f64, f64::max)
        };
        let tilt_hi = max_of(|c| c.tilt_q3_deg).max(5.0) * 1.1;
        let time_hi = max_of(|c| c.touchdown_time_median_secs).max(1.0) * 1.1;
        for (k, area) in panels.iter().enumerate() {
            let (y_hi, y_desc) = match k {
                0 => (105.0, "success rate (%)"),
                1 => (tilt_hi, "touchdown tilt (deg)"),
                _ => (time_hi, "touchdown time (s)"),
            };
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(x_range.clone(), 0.0..y_hi)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(if k == 2 { self.axis } else { "" })
                .y_desc(y_desc)
                .draw()
                .map_err(err)?;
            if k == 1 {
                let limit = 0.3f64.atan().to_degrees();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x_range.start, limit), (x_range.end, limit)],
                        BLACK.mix(0.4),
                    )))
                    .map_err(err)?;
            }
            for (j, &s) in self.strategies.iter().enumerate() {
                let style = colour(s);
                // Strategies side by side by a hair, so IQR bars do not hide each other.
                let shift = pad * 0.25 * (j as f64 - 0.5 * (self.strategies.len() - 1) as f64);
                let pts: Vec<(f64, f64, f64, f64)> = self
                    .points
                    .iter()
                    .filter_map(|&(i, x)| {
                        let c = sweep_cell(self.cells, s, i)?;
                        let v = match k {
                            0 => (100.0 * c.success_rate, f64::NAN, f64::NAN),
                            1 => (c.tilt_median_deg, c.tilt_q1_deg, c.tilt_q3_deg),
                            _ => (c.touchdown_time_median_secs, f64::NAN, f64::NAN),
                        };
                        v.0.is_finite().then_some((x + shift, v.0, v.1, v.2))
                    })
                    .collect();
                chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|p| (p.0, p.1)),
                        style.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(s.name())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 14, y)], style.stroke_width(2))
                    });
                chart
                    .draw_series(
                        pts.iter()
                            .map(|p| Circle::new((p.0, p.1), 3, style.filled())),
                    )
                    .map_err(err)?;
                chart
                    .draw_series(pts.iter().filter(|p| p.2.is_finite()).map(|p| {
                        ErrorBar::new_vertical(p.0, p.2, p.1, p.3, style.stroke_width(1), 6)
                    }))
                    .map_err(err)?;
            }
            if k == 0 {
                draw_legend(&mut chart, SeriesLabelPosition::MiddleLeft)?;
            }
        }
        Ok(())
    }
}

/// A sweep's cell of strategy `s` at condition `point` (over every start).
fn sweep_cell(cells: &[CellSummary], s: Strategy, point: usize) -> Option<&CellSummary> {
    cells
        .iter()
        .find(|c| c.strategy == s && c.point == point && c.start.is_none())
}

/// A sweep's conditions grouped by axis, in order: `(axis, [(index, display value)])`.
fn sweep_axes(e: Experiment) -> Vec<(&'static str, Vec<(usize, f64)>)> {
    let mut axes: Vec<(&'static str, Vec<(usize, f64)>)> = Vec::new();
    for (i, c) in e.conditions().iter().enumerate() {
        let Some(axis) = c.axis() else { continue };
        match axes.iter_mut().find(|(a, _)| *a == axis) {
            Some((_, v)) => v.push((i, c.display_value())),
            None => axes.push((axis, vec![(i, c.display_value())])),
        }
    }
    axes
}

fn axis_slug(axis: &str) -> &'static str {
    if axis.contains("drop") {
        "drop"
    } else if axis.contains("latency") {
        "latency"
    } else if axis.contains("outage") {
        "outage"
    } else if axis.contains("significant wave height") {
        "height"
    } else {
        "amplitude"
    }
}

/// The figures of a sweep: one per axis.
fn sweep_figures(
    dir: &Path,
    e: Experiment,
    preset: Preset,
    cells: &[CellSummary],
) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for (axis, points) in sweep_axes(e) {
        let stem = format!("{}-{}", crate::summary::stem(e, preset), axis_slug(axis));
        render(
            dir,
            &stem,
            (900, 1000),
            &SweepChart {
                title: format!(
                    "{}: success, touchdown tilt and time against the {axis}",
                    e.name()
                ),
                axis,
                points,
                cells,
                strategies: e.strategies(),
            },
        )?;
        out.push((
            stem,
            format!(
                "Success rate, touchdown tilt (median and IQR; the grey line is the friction limit, 16.7°) and touchdown time (median) against the {axis}, per strategy, over every start."
            ),
        ));
    }
    Ok(out)
}

/// What a sweep shows, in sentences computed from its cells.
fn sweep_findings(e: Experiment, cells: &[CellSummary]) -> Vec<String> {
    let mut v = Vec::new();
    let get = |s: Strategy, i: usize| sweep_cell(cells, s, i);
    let pct = |x: f64| format!("{:.0} %", 100.0 * x);
    for (axis, points) in sweep_axes(e) {
        let axis = axis.split(" (").next().unwrap_or(axis);
        let (first, last) = (points[0], points[points.len() - 1]);
        let label = |i: usize| e.conditions()[i].label();
        for &s in e.strategies() {
            let (Some(a), Some(b)) = (get(s, first.0), get(s, last.0)) else {
                continue;
            };
            // The largest value up to which every condition keeps success ≥ 90 %.
            let holds = points
                .iter()
                .take_while(|&&(i, _)| get(s, i).is_some_and(|c| c.success_rate >= 0.9))
                .last()
                .map(|&(i, _)| i);
            let holds = match holds {
                Some(i) if i == last.0 => "success stays ≥ 90 % over the whole sweep".to_string(),
                Some(i) => format!("success stays ≥ 90 % up to {}", label(i)),
                None => "success is below 90 % from the start of the sweep".to_string(),
            };
            v.push(format!(
                "{s}, {axis}: success {} at {} → {} at {}; median tilt {:.1}° → {:.1}°; median touchdown time {:.2} s → {:.2} s; {holds}.",
                pct(a.success_rate),
                label(first.0),
                pct(b.success_rate),
                label(last.0),
                a.tilt_median_deg,
                b.tilt_median_deg,
                a.touchdown_time_median_secs,
                b.touchdown_time_median_secs,
            ));
        }
        if e.strategies().contains(&Strategy::Proposed) {
            let above: Vec<bool> = points
                .iter()
                .filter_map(|&(i, _)| {
                    Some(
                        get(Strategy::Proposed, i)?.success_rate
                            >= get(Strategy::Cooperative, i)?.success_rate,
                    )
                })
                .collect();
            let n = above.iter().filter(|&&b| b).count();
            v.push(format!(
                "Along the {axis}, proposed's success rate is at least cooperative's at {n} of {} conditions.",
                above.len()
            ));
        }
    }
    v
}

/// What a sweep varies, and why it is worth running.
fn sweep_says(e: Experiment) -> &'static str {
    match e {
        Experiment::Comms => {
            "not in the paper. Each agent plans on the last goal it received from the other, so a lossy or slow link leaves it planning on stale goals. Harsh waves, cooperative against proposed; goal messages are dropped with probability 0-50 % (latency at the base's), then delayed by 0-1 s (no drops), then lost both ways in one outage of 0.5-3 s from 2 s trial time. An agent judges the other's goal by its delay on arrival (at most 1.5 s) and the silence since (at most 0.5 s), and gives up after 5 aborted descents (outcome gave-up). Seeds are paired across conditions."
        }
        Experiment::Waves => {
            "not in the paper. The four strategies of Experiment 2 as the wave amplitude A grows from a still deck (0) past calm (2.3) and harsh (8) to 12 °/m. Seeds are paired across conditions."
        }
        Experiment::Sea => {
            "not in the paper: the paper's title, a surface vessel in waves. The pad is the deck of a small vessel (the Otter USV's seakeeping numbers) in a JONSWAP sea (T_p = 2 s, γ = 3.3, cos² spreading) of significant height 0.1, 0.2 and 0.3 m; the deck rolls, pitches and heaves irregularly, and a touchdown fails if it is faster than 0.5 m/s relative to the heaving deck. cooperative lands without timing; proposed times the descent with the deck oracle (the future known exactly); gp-mean with the paper's periodic GP learned from 50 deck samples over the minute before the trial; predictor with the deck-motion predictor (AR models fitted online to the last 30 s). The timing maps price a rising deck as well as tilt, the gate asks the whole horizon to be quiet, and the vehicle holds and descends relative to the deck's measured height (docs/DECISIONS.md, \"Landing on a heaving deck\"). The carrier is the vessel itself: Fossen's 3-DOF manoeuvring model of the Otter (surge, sway, yaw with added mass and damping), its MPC commanding surge force and yaw moment, its heading and speed setting the encounter frequency; it holds station by thrust against its own coasting, not by stopping like the unicycle. Under proposed and predictor the vessel also turns to the heading where its deck moves least (the heading map from its RAOs and the sea state) before it reports landing possible; cooperative keeps its heading, gp-mean keeps the paper's map alone (docs/DECISIONS.md, \"The platform's spatial job at sea\"). Seeds are paired across conditions and strategies."
        }
        _ => "",
    }
}

/// The figures of one experiment; returns their file stems.
///
/// # Errors
/// A failed write or drawing.
pub fn figures(
    dir: &Path,
    e: Experiment,
    preset: Preset,
    records: &[TrialRecord],
    base: &TrialConfig,
    gp_map: Option<&MapChoice>,
) -> Result<Vec<(String, String)>> {
    let mine: Vec<&TrialRecord> = records.iter().filter(|r| r.key.experiment == e).collect();
    let name = crate::summary::stem(e, preset);
    let name = name.as_str();
    let mut out = Vec::new();
    let stem = format!("{name}-tilt-boxplot");
    render(
        dir,
        &stem,
        (1000, 600),
        &TiltBoxes {
            e,
            title: format!("{} ({} simulator)", e.name(), preset.name()),
            records: &mine,
        },
    )?;
    out.push((
        stem,
        "Touchdown tilt per start and strategy (the paper's box plots): boxes from the lower to the upper quartile with the median, whiskers to the most extreme trial within 1.5 IQR, open circles beyond.".to_string(),
    ));

    let a = base.platform.arena_half_width_m();
    let stem = format!("{name}-landing-xy");
    render(
        dir,
        &stem,
        (700, 700),
        &Scatter {
            title: format!("{name}: touchdown locations (× = failed)"),
            x_desc: "x (m)",
            y_desc: "y (m)",
            x_range: -a - 0.1..a + 0.1,
            y_range: -a - 0.1..a + 0.1,
            square: Some(a),
            data_box: (e == Experiment::Exp3).then(|| {
                let plan = dmpc::learn::SamplingPlan::default();
                (plan.q_lo, plan.q_hi)
            }),
            records: &mine,
            strategies: e.strategies(),
            value: |r| (r.result.touchdown_world_m[0], r.result.touchdown_world_m[1]),
        },
    )?;
    out.push((
        stem,
        if e == Experiment::Exp3 {
            "Where the vehicles met, in the arena; failures marked ×; the dashed box is the GP's training data.".to_string()
        } else {
            "Where the vehicles met, in the arena; failures marked ×.".to_string()
        },
    ));

    let h = 0.5 * base.pad.side_m;
    let stem = format!("{name}-pad-points");
    render(
        dir,
        &stem,
        (700, 700),
        &Scatter {
            title: format!("{name}: contact points on the pad"),
            x_desc: "pad x (m)",
            y_desc: "pad y (m)",
            x_range: -h - 0.05..h + 0.05,
            y_range: -h - 0.05..h + 0.05,
            square: Some(h),
            data_box: None,
            records: &mine,
            strategies: e.strategies(),
            value: |r| (r.result.touchdown_pad_m[0], r.result.touchdown_pad_m[1]),
        },
    )?;
    out.push((
        stem,
        "Contact points in the pad's frame (the 0.5 m square).".to_string(),
    ));

    let (lin_max, rot_max) = mine.iter().fold((0.1_f64, 1e-3_f64), |(l, r), x| {
        (
            l.max(x.result.mean_linear_energy_j),
            r.max(x.result.mean_rotational_energy_j),
        )
    });
    let stem = format!("{name}-energy");
    render(
        dir,
        &stem,
        (800, 600),
        &Scatter {
            title: format!("{name}: platform linear vs pad rotational kinetic energy"),
            x_desc: "mean linear KE ½mv² (J)",
            y_desc: "mean rotational KE ½I(α̇²+β̇²) (J)",
            x_range: 0.0..lin_max * 1.1,
            y_range: 0.0..rot_max * 1.1,
            square: None,
            data_box: None,
            records: &mine,
            strategies: e.strategies(),
            value: |r| {
                (
                    r.result.mean_linear_energy_j,
                    r.result.mean_rotational_energy_j,
                )
            },
        },
    )?;
    out.push((
        stem,
        "Mean kinetic energies per trial (paper Fig. ex2_4).".to_string(),
    ));

    out.push(timeseries_figure(dir, e, preset, base, gp_map)?);
    Ok(out)
}

/// The time series of trial 0 at the first start, cooperative and the experiment's last
/// strategy, run again with a trace.
fn timeseries_figure(
    dir: &Path,
    e: Experiment,
    preset: Preset,
    base: &TrialConfig,
    gp_map: Option<&MapChoice>,
) -> Result<(String, String)> {
    let name = crate::summary::stem(e, preset);
    let name = name.as_str();
    // Time series of trial 0 at the first start: cooperative and the last strategy.
    let strategies = e.strategies();
    let mut traces = Vec::new();
    for &s in [Strategy::Cooperative, strategies[strategies.len() - 1]].iter() {
        let key = TrialKey {
            experiment: e,
            strategy: s,
            point: 0,
            start: 0,
            trial: 0,
            realism: preset,
        };
        let map = if s.uses_gp() {
            gp_map.cloned().unwrap_or(MapChoice::Oracle)
        } else {
            MapChoice::Oracle
        };
        let mut trace = Trace::default();
        let r = run_trial(&key.config(base), &map, &mut trace)?;
        traces.push((
            format!(
                "{}: {}, {:.1}°",
                strategy_in_words(s),
                r.outcome.reason(),
                r.touchdown_tilt_deg
            ),
            s,
            trace.samples,
        ));
    }
    let stem = format!("{name}-timeseries");
    render(
        dir,
        &stem,
        (1000, 700),
        &TimeSeries {
            title: format!(
                "{name}: height above the deck and tilt, start {}",
                start_label(e.starts()[0])
            ),
            traces: &traces,
        },
    )?;
    Ok((
        stem,
        "One trial of each of two strategies against time.".to_string(),
    ))
}

/// The summary table of one preset, its heading naming the preset:
/// `### exp2, testbed simulator (harsh waves, ...)`.
fn preset_table(e: Experiment, p: Preset, cells: &[CellSummary]) -> String {
    crate::summary::summary_table(e, cells).replacen(
        &format!("### {} ", e.name()),
        &format!("### {}, {} simulator ", e.name(), p.name()),
        1,
    )
}

/// Writes REPORT.md and the figures into `dir`: per experiment the paper's claims in a
/// paper | ideal | testbed table, a paragraph per claim under the testbed, and per preset
/// that ran its summary table and figures.
///
/// # Errors
/// A failed write, drawing or trial.
pub fn write_report(
    dir: &Path,
    exps: &[Experiment],
    records: &[TrialRecord],
    base: &TrialConfig,
    gp_map: Option<&MapChoice>,
    wall_secs: f64,
    jobs: usize,
) -> Result<()> {
    let mut md = String::from("# dmpc experiments\n\n");
    let _ = writeln!(
        md,
        "Generated by `dmpc-cli experiment`: {} trials ({} per strategy and start; the paper ran 5), {} worker threads, {:.1} s of wall time in the last run. The paper's numbers are from MODEL.md §9; ours are from the trials in `trials/` (a JSON record each; the CSV files hold one row per trial). Each experiment ran under the **ideal** simulator of MODEL.md §8 and/or the **testbed** (`--realism`; the realism model `{}`, every parameter and its source in docs/DECISIONS.md), with the same seeds. Success rates carry 95 % Wilson intervals, median tilts and reductions 95 % percentile-bootstrap intervals ({} resamples).\n",
        records.len(),
        records.iter().map(|r| r.key.trial + 1).max().unwrap_or(0),
        jobs,
        wall_secs,
        base.realism.label(),
        dmpc::experiment::BOOTSTRAP_RESAMPLES,
    );
    // Split by preset once, not once per experiment.
    let presets: Vec<(Preset, Vec<TrialRecord>)> = Preset::ALL
        .into_iter()
        .map(|p| (p, crate::summary::of_preset(records, p)))
        .collect();
    for &e in exps {
        let by_preset: Vec<&(Preset, Vec<TrialRecord>)> = presets
            .iter()
            .filter(|(_, rs)| rs.iter().any(|r| r.key.experiment == e))
            .collect();
        let cells: Vec<(Preset, Vec<CellSummary>)> = by_preset
            .iter()
            .map(|(p, rs)| (*p, crate::summary::cells_that_ran(e, rs)))
            .collect();
        let _ = writeln!(md, "## {}\n", e.name());
        if e.is_sweep() {
            let _ = writeln!(md, "**The paper:** {}\n", sweep_says(e));
            let mut forecast_drawn = false;
            for (p, c) in &cells {
                md.push_str(&preset_table(e, *p, c));
                md.push_str("\n**What the sweep shows:**\n\n");
                for text in sweep_findings(e, c) {
                    let _ = writeln!(md, "- {text}");
                }
                md.push('\n');
                if e == Experiment::Sea {
                    let rs: Vec<&TrialRecord> = by_preset
                        .iter()
                        .filter(|(q, _)| q == p)
                        .flat_map(|(_, rs)| rs.iter().filter(|r| r.key.experiment == e))
                        .collect();
                    md.push_str(&crate::sea_report::section(&rs));
                    md.push('\n');
                    let stem = format!("{}-touchdowns", crate::summary::stem(e, *p));
                    render(
                        dir,
                        &stem,
                        (800, 600),
                        &Scatter {
                            title: format!(
                                "{}: touchdown tilt and speed relative to the deck (× = failed)",
                                stem
                            ),
                            x_desc: "touchdown tilt (deg)",
                            y_desc: "touchdown speed relative to the deck (m/s)",
                            x_range: 0.0..12.0,
                            y_range: -0.2..1.2,
                            square: None,
                            data_box: None,
                            records: &rs,
                            strategies: e.strategies(),
                            value: |r| (r.result.touchdown_tilt_deg, r.result.touchdown_speed_m_s),
                        },
                    )?;
                    let caption = "Every touchdown at sea, all three seas: its tilt and its speed relative to the heaving deck (a landing fails above 0.5 m/s); failures marked ×, time-outs (no touchdown) not shown.";
                    let _ = writeln!(
                        md,
                        "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
                    );
                    // The predictor against the deck: the deck and its measurements are
                    // the same under either preset, so once.
                    if !forecast_drawn {
                        forecast_drawn = true;
                        let (stem, caption) = crate::sea_report::forecast_figure(dir, *p, base)?;
                        let _ = writeln!(
                            md,
                            "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
                        );
                    }
                }
                for (stem, caption) in sweep_figures(dir, e, *p, c)? {
                    let _ = writeln!(
                        md,
                        "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
                    );
                }
            }
            continue;
        }
        let _ = writeln!(md, "**The paper:** {}\n", claims::paper_says(e));
        md.push_str(&claims::claim_table(e, &cells));
        let ideal = cells
            .iter()
            .find(|(p, _)| *p == Preset::Ideal)
            .map(|(_, c)| c.as_slice());
        if let Some((_, testbed)) = cells.iter().find(|(p, _)| *p == Preset::Testbed) {
            let rs: Vec<&TrialRecord> = by_preset
                .iter()
                .filter(|(p, _)| *p == Preset::Testbed)
                .flat_map(|(_, rs)| rs.iter().filter(|r| r.key.experiment == e))
                .collect();
            md.push_str("\n**Claim by claim, under the testbed:**\n\n");
            md.push_str(&claims::claim_paragraphs(e, ideal, testbed, &rs));
        }
        if let Some(ideal) = ideal {
            md.push_str("\n**Where the ideal simulator differs from the paper, and why:**\n\n");
            for text in claims::differences(e, ideal) {
                let _ = writeln!(md, "- {text}");
            }
        }
        md.push('\n');
        for ((p, c), (_, rs)) in cells.iter().zip(&by_preset) {
            md.push_str(&preset_table(e, *p, c));
            md.push('\n');
            for (stem, caption) in figures(dir, e, *p, rs, base, gp_map)? {
                let _ = writeln!(
                    md,
                    "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
                );
            }
        }
    }
    md.push_str("## Configuration\n\nEvery trial used this base configuration; the experiment set the strategy, the wave, the platform start and the seed, and under the ideal simulator switched every `[realism]` table off.\n\n```toml\n");
    md.push_str(&base.to_toml()?);
    md.push_str("```\n");
    std::fs::write(dir.join("REPORT.md"), md)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::BoxStats;

    #[test]
    fn whiskers_end_at_the_most_extreme_data_within_one_and_a_half_iqr() {
        // Quartiles 2 and 4 (linear interpolation), fences −1 and 7: the whiskers are the
        // data 1 and 4 (not the fences), and 100 is an outlier.
        let b = BoxStats::of(&[4.0, 1.0, 100.0, 2.0, 3.0]).unwrap();
        assert_eq!((b.q1, b.median, b.q3), (2.0, 3.0, 4.0));
        assert_eq!((b.low, b.high), (1.0, 4.0));
        assert_eq!(b.outliers, vec![100.0]);
        // Without outliers the whiskers are the extremes; non-finite values are left out.
        let b = BoxStats::of(&[1.0, 2.0, f64::NAN, 3.0]).unwrap();
        assert_eq!((b.low, b.high), (1.0, 3.0));
        assert!(b.outliers.is_empty());
        assert!(BoxStats::of(&[f64::NAN]).is_none());
    }
}
