//! The figures' common ground (plotters, PNG and SVG, with a shipped font: no system
//! fonts needed): a figure drawer, its rendering to both files, the strategies' colours.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use dmpc::Strategy;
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
pub(crate) fn colour(s: Strategy) -> RGBColor {
    match s {
        Strategy::Cooperative => RGBColor(214, 39, 40),
        Strategy::UavTilt => RGBColor(255, 127, 14),
        Strategy::UsvTilt => RGBColor(148, 103, 189),
        Strategy::Proposed => RGBColor(31, 119, 180),
        Strategy::GpMean => RGBColor(44, 160, 44),
        Strategy::GpMeanVar => RGBColor(23, 190, 207),
        Strategy::Predictor => RGBColor(140, 86, 75),
    }
}

/// A figure's drawing area.
pub(crate) type Area<'a, DB> = DrawingArea<DB, Shift>;

/// A drawing error as an `anyhow` error.
pub(crate) fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing a figure: {e:?}")
}

/// A figure drawer generic over the backend.
pub(crate) trait Figure {
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &Area<'_, DB>) -> Result<()>;
}

/// Renders `fig` to `dir/name.png` and `dir/name.svg` at `size` pixels.
pub(crate) fn render(dir: &Path, name: &str, size: (u32, u32), fig: &impl Figure) -> Result<()> {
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

/// Draws the chart's legend at `position`, on a light box (every figure's style).
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(err)
}
