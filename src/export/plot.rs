//! Line charts as PNG (plotters on an in-memory RGB buffer, encoded by
//! [`super::write_rgb_png`]): panels of lines with optional shaded bands,
//! for the per-episode `coverage.png` and the bench's coverage curves.
//! Text uses the bundled DejaVu Sans (`assets/fonts`, Bitstream Vera
//! licence), so charts look the same on every machine, fonts installed or not.

use std::path::Path;
use std::sync::Once;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::error::{Error, Result};

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name charts ask for.
pub const FONT_FAMILY: &str = "sans-serif";

/// Registers the bundled font with plotters (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the bundled DejaVu Sans is a valid font"));
    });
}

/// Colours of successive series (Okabe–Ito, readable with colour-blindness).
pub const PALETTE: [[u8; 3]; 7] = [
    [0, 114, 178],
    [213, 94, 0],
    [0, 158, 115],
    [204, 121, 167],
    [230, 159, 0],
    [86, 180, 233],
    [120, 120, 120],
];

/// One line, and optionally a band `(x, low, high)` shaded behind it.
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub label: String,
    pub color: [u8; 3],
    pub line: Vec<(f64, f64)>,
    pub band: Vec<(f64, f64, f64)>,
    /// Draw a marker at every point (for sparse series such as Chamfer).
    pub markers: bool,
}

/// One chart of a figure.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Logarithmic y axis (values must be > 0).
    pub y_log: bool,
    pub series: Vec<Series>,
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::invalid(path.display().to_string(), format!("plotting failed: {e}"))
}

/// Writes `panels` as one PNG, `columns` panels per row, each `panel_px` in size.
pub fn write_panels_png(
    path: &Path,
    panels: &[Panel],
    columns: usize,
    panel_px: (u32, u32),
) -> Result<()> {
    register_font();
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let (w, h) = (panel_px.0 * columns as u32, panel_px.1 * rows as u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((rows, columns));
        for (area, p) in areas.iter().zip(panels) {
            let (lo, hi) = p.y_range;
            if p.y_log {
                let lo = lo.max(1e-9);
                draw_panel(area, p, (lo..hi.max(lo * 10.0)).log_scale())
            } else {
                draw_panel(area, p, lo..hi)
            }
            .map_err(|e| plot_err(path, e))?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    super::write_rgb_png(path, w, h, &buf)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_panel<Y>(area: &Area<'_>, p: &Panel, y: Y) -> std::result::Result<(), String>
where
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let x = p.x_range.0..p.x_range.1.max(p.x_range.0 + 1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FONT_FAMILY, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .label_style((FONT_FAMILY, 13))
        .light_line_style(RGBColor(236, 236, 236))
        .draw()
        .map_err(e)?;
    for s in &p.series {
        let c = RGBColor(s.color[0], s.color[1], s.color[2]);
        if s.band.len() > 1 {
            let mut poly: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
            poly.extend(s.band.iter().rev().map(|b| (b.0, b.1)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
                .map_err(e)?;
        }
        let drawn = chart
            .draw_series(LineSeries::new(s.line.iter().copied(), c.stroke_width(2)))
            .map_err(e)?;
        if !s.label.is_empty() {
            drawn.label(&s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
            });
        }
        if s.markers {
            chart
                .draw_series(s.line.iter().map(|&pt| Circle::new(pt, 3, c.filled())))
                .map_err(e)?;
        }
    }
    if p.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .label_font((FONT_FAMILY, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_lines_bands_and_text_into_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let series = Series {
            label: "a".into(),
            color: PALETTE[0],
            line: (0..10).map(|i| (i as f64, i as f64 * 10.0)).collect(),
            band: (0..10)
                .map(|i| (i as f64, i as f64 * 8.0, i as f64 * 11.0))
                .collect(),
            markers: true,
        };
        let lin = Panel {
            title: "linear".into(),
            x_label: "step".into(),
            y_label: "coverage %".into(),
            x_range: (0.0, 9.0),
            y_range: (0.0, 100.0),
            series: vec![series.clone()],
            ..Default::default()
        };
        let log = Panel {
            y_log: true,
            y_range: (1.0, 100.0),
            ..lin.clone()
        };
        write_panels_png(&path, &[lin, log], 2, (320, 240)).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (640, 240));
        // The series colour appears (line and band), and dark text pixels exist.
        let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        assert!(px.iter().any(|p| *p == PALETTE[0]));
        assert!(px.iter().filter(|p| p.iter().all(|c| *c < 60)).count() > 100);
    }
}
