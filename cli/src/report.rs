//! Figures (plotters, PNG and SVG, with a shipped font: no system fonts needed) and the
//! generated REPORT.md of an experiment run.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use dmpc::experiment::{CellSummary, Experiment, TrialKey, TrialRecord};
use dmpc::sim::{Sample, Trace};
use dmpc::{MapChoice, Strategy, TrialConfig, run_trial};
use plotters::coord::Shift;
use plotters::prelude::*;

static FONT: Once = Once::new();

/// Registers the shipped DejaVu Sans as plotters' "sans-serif" (once per process).
fn register_font() {
    FONT.call_once(|| {
        // The font is compiled in; registering it cannot fail for a valid TTF.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

/// The colour of a strategy in every figure.
fn colour(s: Strategy) -> RGBColor {
    match s {
        Strategy::Cooperative => RGBColor(214, 39, 40),
        Strategy::UavTilt => RGBColor(255, 127, 14),
        Strategy::UsvTilt => RGBColor(148, 103, 189),
        Strategy::Proposed => RGBColor(31, 119, 180),
        Strategy::GpMean => RGBColor(44, 160, 44),
        Strategy::GpMeanVar => RGBColor(23, 190, 207),
    }
}

type Area<'a, DB> = DrawingArea<DB, Shift>;

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing a figure: {e:?}")
}

fn start_label(p: [f64; 2]) -> String {
    format!("({}, {})", p[0], p[1])
}

/// A figure drawer generic over the backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()>;
}

fn render(dir: &Path, name: &str, size: (u32, u32), fig: &impl Figure) -> Result<()> {
    register_font();
    let png = dir.join(format!("{name}.png"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)?;
    }
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(())
}

/// Touchdown tilt per strategy (boxes) and start (groups): the paper's box plots.
struct TiltBoxes<'a> {
    e: Experiment,
    records: &'a [&'a TrialRecord],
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
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{}: touchdown tilt per start and strategy", self.e.name()),
                ("sans-serif", 22),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(labels[..].into_segmented(), 0f32..(max * 1.1) as f32)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("platform start (m)")
            .y_desc("touchdown tilt (deg)")
            .x_label_formatter(&|v| match v {
                SegmentValue::Exact(s) | SegmentValue::CenterOf(s) => (*s).clone(),
                SegmentValue::Last => String::new(),
            })
            .light_line_style(WHITE)
            .draw()
            .map_err(err)?;
        let n = strategies.len() as i32;
        let width = 90 / n.max(1);
        for (i, &s) in strategies.iter().enumerate() {
            let style = colour(s);
            let offset = (i as i32 - (n - 1) / 2) * width - if n % 2 == 0 { width / 2 } else { 0 };
            let mut boxes = Vec::new();
            for (j, label) in labels.iter().enumerate() {
                let v: Vec<f64> = self
                    .records
                    .iter()
                    .filter(|r| r.key.strategy == s && r.key.start == j)
                    .map(|r| r.result.touchdown_tilt_deg)
                    .filter(|t| t.is_finite())
                    .collect();
                if !v.is_empty() {
                    boxes.push((label, Quartiles::new(&v)));
                }
            }
            chart
                .draw_series(boxes.iter().map(|(label, q)| {
                    Boxplot::new_vertical(SegmentValue::CenterOf(*label), q)
                        .width((width - 4).max(4) as u32)
                        .whisker_width(0.5)
                        .style(style)
                        .offset(offset as f64)
                }))
                .map_err(err)?
                .label(s.name())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], style.filled())
                });
        }
        // The friction limit (tan φ = 0.3).
        let limit = 0.3f64.atan().to_degrees() as f32;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    (SegmentValue::Exact(&labels[0]), limit),
                    (SegmentValue::Last, limit),
                ],
                BLACK.mix(0.4),
            )))
            .map_err(err)?
            .label("friction limit 16.7°")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BLACK.mix(0.4)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(err)?;
        Ok(())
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
        for &s in self.strategies {
            let style = colour(s);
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
                        .map(|&(x, y, _)| Circle::new((x, y), 4, style.filled())),
                )
                .map_err(err)?
                .label(s.name())
                .legend(move |(x, y)| Circle::new((x + 5, y), 4, style.filled()));
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| !p.2)
                        .map(|&(x, y, _)| Cross::new((x, y), 5, style.stroke_width(2))),
                )
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(err)?;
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
            let (lo, hi, desc) = if is_height {
                (-0.05, 0.45, "feet above the deck (m)")
            } else {
                (0.0, 35.0, "pad tilt (deg)")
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
                            x.height_above_deck_m.clamp(lo, hi)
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
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK.mix(0.3))
                .draw()
                .map_err(err)?;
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
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::MiddleLeft)
                    .background_style(WHITE.mix(0.9))
                    .border_style(BLACK.mix(0.3))
                    .draw()
                    .map_err(err)?;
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
    } else {
        "amplitude"
    }
}

/// The figures of a sweep: one per axis.
fn sweep_figures(
    dir: &Path,
    e: Experiment,
    cells: &[CellSummary],
) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for (axis, points) in sweep_axes(e) {
        let stem = format!("{}-{}", e.name(), axis_slug(axis));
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
    records: &[TrialRecord],
    base: &TrialConfig,
    gp_map: Option<&MapChoice>,
) -> Result<Vec<(String, String)>> {
    let mine: Vec<&TrialRecord> = records.iter().filter(|r| r.key.experiment == e).collect();
    let name = e.name();
    let mut out = Vec::new();
    let stem = format!("{name}-tilt-boxplot");
    render(dir, &stem, (1000, 600), &TiltBoxes { e, records: &mine })?;
    out.push((
        stem,
        "Touchdown tilt per start and strategy (the paper's box plots).".to_string(),
    ));

    let a = base.platform.model.arena_half_width;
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
            records: &mine,
            strategies: e.strategies(),
            value: |r| (r.result.touchdown_world_m[0], r.result.touchdown_world_m[1]),
        },
    )?;
    out.push((
        stem,
        "Where the vehicles met, in the arena; failures marked ×.".to_string(),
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
        };
        let map = if s.uses_gp() {
            gp_map.cloned().unwrap_or(MapChoice::Oracle)
        } else {
            MapChoice::Oracle
        };
        let mut trace = Trace::default();
        let r = run_trial(&key.config(base), &map, &mut trace)?;
        traces.push((
            format!("{s} ({:?}, {:.1}°)", r.outcome, r.touchdown_tilt_deg),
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
    out.push((
        stem,
        "One trial of each of two strategies against time.".to_string(),
    ));
    Ok(out)
}

/// What the paper reports per experiment (SPEC 9).
fn paper_says(e: Experiment) -> &'static str {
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
        Experiment::Comms | Experiment::Waves => sweep_says(e),
    }
}

fn get(cells: &[CellSummary], s: Strategy, start: Option<usize>) -> Option<&CellSummary> {
    cells.iter().find(|c| c.strategy == s && c.start == start)
}

/// The checks of SPEC 9 "in kind", with our numbers.
fn checks(e: Experiment, cells: &[CellSummary]) -> Vec<(bool, String)> {
    let mut v = Vec::new();
    let n_starts = e.starts().len();
    let reductions = |s: Strategy| -> Vec<f64> {
        (0..n_starts)
            .filter_map(|i| get(cells, s, Some(i)).map(|c| c.tilt_reduction_vs_cooperative))
            .collect()
    };
    let range = |x: &[f64]| {
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{:.0}-{:.0} %", 100.0 * lo, 100.0 * hi)
    };
    let rate = |s: Strategy| get(cells, s, None).map_or(f64::NAN, |c| c.success_rate);
    match e {
        Experiment::Exp1 => {
            let all = e.strategies().iter().all(|&s| rate(s) >= 1.0);
            v.push((all, "every strategy lands 100 %".to_string()));
            let r = reductions(Strategy::Proposed);
            v.push((
                r.iter().all(|&x| x >= 0.6),
                format!(
                    "proposed lowers the median tilt by ≥ 60 % at every start: {}",
                    range(&r)
                ),
            ));
        }
        Experiment::Exp2 => {
            let (p, c, u) = (
                rate(Strategy::Proposed),
                rate(Strategy::Cooperative),
                rate(Strategy::UavTilt),
            );
            v.push((
                p - c >= 0.4,
                format!(
                    "proposed's success rate is ≥ 40 points above cooperative's: {:.0} % vs {:.0} %",
                    100.0 * p,
                    100.0 * c
                ),
            ));
            v.push((
                u > c,
                format!(
                    "uav-tilt's success rate is above cooperative's: {:.0} % vs {:.0} %",
                    100.0 * u,
                    100.0 * c
                ),
            ));
            let r = reductions(Strategy::Proposed);
            v.push((
                r.iter().all(|&x| x >= 0.6),
                format!(
                    "proposed lowers the median tilt at every start: {}",
                    range(&r)
                ),
            ));
            if let (Some(pc), Some(cc)) = (
                get(cells, Strategy::Proposed, None),
                get(cells, Strategy::Cooperative, None),
            ) {
                v.push((
                    pc.mean_linear_energy_j > cc.mean_linear_energy_j
                        && pc.mean_rotational_energy_j < cc.mean_rotational_energy_j,
                    format!(
                        "proposed spends more linear ({:.2} vs {:.2} J) and less rotational ({:.4} vs {:.4} J) kinetic energy",
                        pc.mean_linear_energy_j,
                        cc.mean_linear_energy_j,
                        pc.mean_rotational_energy_j,
                        cc.mean_rotational_energy_j
                    ),
                ));
            }
        }
        Experiment::Exp3 => {
            let (g, c) = (rate(Strategy::GpMean), rate(Strategy::Cooperative));
            let gt = get(cells, Strategy::GpMean, None).map_or(f64::NAN, |x| x.tilt_median_deg);
            let ct =
                get(cells, Strategy::Cooperative, None).map_or(f64::NAN, |x| x.tilt_median_deg);
            v.push((
                gt < ct && g > c,
                format!(
                    "gp-mean lowers the median tilt ({gt:.1}° vs {ct:.1}°) and raises the success rate ({:.0} % vs {:.0} %)",
                    100.0 * g,
                    100.0 * c
                ),
            ));
            // The paper: gp-mean-var "can land at a higher tilt" than gp-mean. Reproduced
            // when its median is higher at one start at least (a median tilt that is not a
            // number, no landing there, counts as not higher).
            let vt = get(cells, Strategy::GpMeanVar, None).map_or(f64::NAN, |x| x.tilt_median_deg);
            let medians: Vec<(f64, f64)> = (0..n_starts)
                .filter_map(|i| {
                    let var = get(cells, Strategy::GpMeanVar, Some(i))?.tilt_median_deg;
                    let mean = get(cells, Strategy::GpMean, Some(i))?.tilt_median_deg;
                    Some((var, mean))
                })
                .collect();
            let higher = medians.iter().filter(|(var, mean)| var > mean).count();
            let per_start: Vec<String> = medians
                .iter()
                .map(|(var, mean)| format!("{var:.1}° vs {mean:.1}°"))
                .collect();
            v.push((
                higher > 0,
                format!(
                    "gp-mean-var lands at a higher median tilt than gp-mean at {higher} of {} starts ({}; over all starts {vt:.1}° vs {gt:.1}°)",
                    medians.len(),
                    per_start.join(", ")
                ),
            ));
        }
        // Sweeps have findings, not the paper's claims (see `sweep_findings`).
        Experiment::Comms | Experiment::Waves => {}
    }
    v
}

/// Where our numbers differ from the paper's (SPEC 9), by how much, and why.
fn differences(e: Experiment, cells: &[CellSummary]) -> Vec<String> {
    let n_starts = e.starts().len();
    let reductions: Vec<f64> = (0..n_starts)
        .filter_map(|i| {
            get(cells, Strategy::Proposed, Some(i)).map(|c| c.tilt_reduction_vs_cooperative)
        })
        .collect();
    let lo = reductions.iter().copied().fold(f64::INFINITY, f64::min) * 100.0;
    let hi = reductions.iter().copied().fold(f64::NEG_INFINITY, f64::max) * 100.0;
    let rate = |s: Strategy| get(cells, s, None).map_or(f64::NAN, |c| c.success_rate);
    let tilt = |s: Strategy| get(cells, s, None).map_or(f64::NAN, |c| c.tilt_median_deg);
    let simulator = "our trials run in the kinematic simulator of SPEC 8, the paper's on its \
        physical testbed (paper section V): here the pad follows the wave command with only \
        its clamp, 0.5° quantum and 135°/s rate limit, and the vehicles have no tracking \
        error beyond SPEC 8's feedback noise, so what the testbed adds (servo lag and \
        backlash, the Crazyflie's tracking error, radio and WiFi delays) is absent here";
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
                 in simulation that model is exactly the wave the pad follows, so the \
                 learned map is close to the truth; on the testbed the pad's real motion \
                 departs from the model. Besides, {simulator}.",
                red - 32.0,
                100.0 * (g - c)
            )]
        }
        Experiment::Comms | Experiment::Waves => Vec::new(),
    }
}

/// Writes REPORT.md and the figures into `dir`.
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
        "Generated by `dmpc-cli experiment`: {} trials, {} worker threads, {:.1} s of wall time in the last run. The paper's numbers are from SPEC 9; ours are from the trials in `trials/` (a JSON record each; the CSV files hold one row per trial).\n",
        records.len(),
        jobs,
        wall_secs
    );
    for &e in exps {
        let cells = crate::summary::cells_that_ran(e, records);
        let _ = writeln!(md, "## {}\n", e.name());
        md.push_str(&crate::summary::summary_table(e, &cells));
        if e.is_sweep() {
            let _ = writeln!(md, "\n**The paper:** {}\n", paper_says(e));
            md.push_str("**What the sweep shows:**\n\n");
            for text in sweep_findings(e, &cells) {
                let _ = writeln!(md, "- {text}");
            }
            md.push('\n');
            for (stem, caption) in sweep_figures(dir, e, &cells)? {
                let _ = writeln!(
                    md,
                    "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
                );
            }
            continue;
        }
        let _ = writeln!(md, "\n**The paper:** {}\n", paper_says(e));
        md.push_str("**Ours, in kind:**\n\n");
        for (ok, text) in checks(e, &cells) {
            let _ = writeln!(md, "- {} {text}", if ok { "✓" } else { "✗" });
        }
        md.push_str("\n**Where we differ, and why:**\n\n");
        for text in differences(e, &cells) {
            let _ = writeln!(md, "- {text}");
        }
        md.push('\n');
        for (stem, caption) in figures(dir, e, records, base, gp_map)? {
            let _ = writeln!(
                md,
                "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n"
            );
        }
    }
    md.push_str("## Configuration\n\nEvery trial used this base configuration; the experiment set the strategy, the wave, the platform start and the seed.\n\n```toml\n");
    md.push_str(&base.to_toml()?);
    md.push_str("```\n");
    std::fs::write(dir.join("REPORT.md"), md)?;
    Ok(())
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
            .find(|(_, text)| text.starts_with("gp-mean-var"))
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
        let ok = |cells: &[CellSummary]| checks(Experiment::Exp3, cells)[0].0;
        assert!(ok(&exp3([4.0; 3], [3.0; 3])));
        // Steeper than cooperative: not reproduced.
        assert!(!ok(&exp3([12.0; 3], [3.0; 3])));
    }
}
