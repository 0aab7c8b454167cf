//! The stress plots: one PNG per series kind (the CFL sweep's largest density error over the
//! factor, the long run's kinetic energy over time, the f32 against f64 difference over
//! time), one line per solver and wall kind, drawn like the validation plots (plotters into
//! an RGB buffer, DejaVu Sans compiled in, the png crate).

use super::report::Curve;
use crate::validate::plot::{draw_legend, register_fonts, write_png};
use plotters::prelude::*;
use std::path::Path;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 560;
/// Solvers by colour, wall kinds by line style (particles solid, SDF thin).
const SOLVER_COLOURS: [(&str, RGBColor); 3] = [
    ("wcsph", RGBColor(230, 120, 0)),
    ("iisph", RGBColor(0, 140, 70)),
    ("dfsph", RGBColor(20, 60, 220)),
];

/// What one plot shows.
pub struct PlotSpec<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// A log10 y axis (values <= 0 are left out).
    pub log_y: bool,
}

fn colour(solver: &str) -> RGBColor {
    SOLVER_COLOURS
        .iter()
        .find(|(s, _)| *s == solver)
        .map_or(BLACK, |(_, c)| *c)
}

/// Plot `curves` into `path`; points that are not finite (or not positive on a log axis)
/// are left out. An empty set of points draws empty axes.
pub fn plot_curves(path: &Path, spec: &PlotSpec<'_>, curves: &[Curve]) -> Result<(), String> {
    register_fonts();
    let y_of = |y: f64| if spec.log_y { y.log10() } else { y };
    let usable = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!spec.log_y || p.1 > 0.0);
    let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in curves.iter().flat_map(|c| &c.points).filter(|p| usable(p)) {
        b = (b.0.min(p.0), b.1.max(p.0), b.2.min(y_of(p.1)), b.3.max(y_of(p.1)));
    }
    if !b.0.is_finite() {
        b = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |lo: f64, hi: f64| {
        let d = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
        (lo - d, hi + d)
    };
    let (x0, x1) = pad(b.0, b.1);
    let (y0, y1) = pad(b.2, b.3);
    let mut buffer = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let points_of = |curve: &Curve| -> Vec<(f64, f64)> { curve.points.iter().copied().filter(usable).collect() };
        if spec.log_y {
            let mut chart = chart_builder(&root, spec.title)
                .build_cartesian_2d(x0..x1, (10f64.powf(y0)..10f64.powf(y1)).log_scale())
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(spec.x_label)
                .y_desc(spec.y_label)
                .y_label_formatter(&|v: &f64| format!("{v:.0e}"))
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|e| e.to_string())?;
            draw_curves(&mut chart, curves, &points_of)?;
        } else {
            let mut chart = chart_builder(&root, spec.title)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(spec.x_label)
                .y_desc(spec.y_label)
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|e| e.to_string())?;
            draw_curves(&mut chart, curves, &points_of)?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    write_png(path, WIDTH, HEIGHT, &buffer)
}

/// One line (and its points) per curve, coloured by solver, thinner for SDF walls; the legend.
fn draw_curves<'a, CT>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    curves: &[Curve],
    points_of: &dyn Fn(&Curve) -> Vec<(f64, f64)>,
) -> Result<(), String>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    for curve in curves {
        let c = colour(curve.combination.solver);
        let width = if curve.combination.boundary == "particles" {
            2
        } else {
            1
        };
        let points = points_of(curve);
        chart
            .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(width)))
            .map_err(|e| e.to_string())?
            .label(curve.label())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width)));
        chart
            .draw_series(points.iter().map(|p| Circle::new(*p, 2, c.filled())))
            .map_err(|e| e.to_string())?;
    }
    draw_legend(chart)
}

fn chart_builder<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut b = ChartBuilder::on(root);
    b.caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70);
    b
}
