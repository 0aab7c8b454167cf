//! One PNG per case: a panel per compared quantity, the reference as dots, each resolution's
//! simulated curve as a line. plotters draws into an RGB buffer (no image crate) with the
//! DejaVu Sans font compiled in (no system fonts); the png crate encodes it.

use super::{CaseRun, ValidateError};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::path::Path;
use std::sync::Once;

const PANEL_WIDTH: u32 = 720;
const HEIGHT: u32 = 520;

/// Reference colours (dots) and resolution colours (lines), coarse to fine.
const REFERENCE_COLOURS: [RGBColor; 3] = [BLACK, RGBColor(120, 120, 120), RGBColor(150, 80, 0)];
const RUN_COLOURS: [RGBColor; 3] = [RGBColor(230, 120, 0), RGBColor(0, 140, 70), RGBColor(20, 60, 220)];

pub(crate) fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // DejaVu Sans is a valid font; a failure would only leave the text out.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn bounds(runs: &[(String, u32, CaseRun)], panel: usize) -> (f64, f64, f64, f64) {
    let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |&(x, y): &(f64, f64)| {
        if x.is_finite() && y.is_finite() {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    };
    for (_, _, r) in runs {
        let p = &r.panels[panel];
        p.reference.iter().flat_map(|c| &c.points).for_each(&mut take);
        p.simulated.points.iter().for_each(&mut take);
    }
    if !b.0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |lo: f64, hi: f64| {
        let d = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
        (lo - d, hi + d)
    };
    let (x0, x1) = pad(b.0, b.1);
    let (y0, y1) = pad(b.2, b.3);
    (x0, x1, y0, y1)
}

pub fn plot_case(name: &str, runs: &[(String, u32, CaseRun)], path: &Path) -> Result<(), ValidateError> {
    let fail = |e: String| ValidateError::Plot {
        path: path.to_path_buf(),
        message: e,
    };
    let Some((_, _, first)) = runs.first() else {
        return Ok(());
    };
    register_fonts();
    let panels = first.panels.len().max(1);
    let (w, h) = (PANEL_WIDTH * panels as u32, HEIGHT);
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let areas = root.split_evenly((1, panels));
        for (k, area) in areas.iter().enumerate() {
            let panel = &first.panels[k];
            let (x0, x1, y0, y1) = bounds(runs, k);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name}: {}", panel.title), ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| fail(e.to_string()))?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label)
                .y_desc(panel.y_label)
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|e| fail(e.to_string()))?;
            for (c, curve) in panel.reference.iter().enumerate() {
                let colour = REFERENCE_COLOURS[c % REFERENCE_COLOURS.len()];
                let shape = move |p: (f64, f64)| Circle::new(p, 3, colour.filled());
                chart
                    .draw_series(curve.points.iter().map(|p| shape(*p)))
                    .map_err(|e| fail(e.to_string()))?
                    .label(curve.label.clone())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
            }
            for (r, (label, _, run)) in runs.iter().enumerate() {
                let colour = RUN_COLOURS[r % RUN_COLOURS.len()];
                let curve = &run.panels[k].simulated;
                chart
                    .draw_series(LineSeries::new(curve.points.iter().copied(), colour.stroke_width(2)))
                    .map_err(|e| fail(e.to_string()))?
                    .label(format!("adasph {label}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            }
            draw_legend(&mut chart).map_err(fail)?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    write_png(path, w, h, &buffer).map_err(fail)
}

/// The legend of the labelled series, top left on a translucent white box (every plot of
/// the facade draws it the same way).
pub(crate) fn draw_legend<'a, CT>(chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>) -> Result<(), String>
where
    CT: plotters::coord::CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

pub(crate) fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())
}
