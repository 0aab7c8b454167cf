//! The Pareto front of error against wall time, and pareto.png: one panel per scene and error
//! measure, wall time and error on log scales, a marker shape and colour per solver (filled:
//! cpu, hollow: gpu), the min-max spread of the wall time as a horizontal bar, the front as a
//! line. Drawn with plotters as the validation plots are (crate::validate::plot: the
//! compiled-in font, the png encoder).

use super::{BenchReport, BenchScene, Row};
use crate::validate::plot::{register_fonts, write_png};
use adasph_runtime::BackendSelector;
use plotters::prelude::*;
use std::path::Path;

/// The points that no other point beats in both coordinates (both to be minimised), sorted
/// by the first: along the front the first coordinate rises and the second falls strictly.
/// Points with a coordinate that is not finite are left out; of equal points the first is
/// kept.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&k| points[k].0.is_finite() && points[k].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
            .then(a.cmp(&b))
    });
    let mut front: Vec<usize> = Vec::new();
    let mut best = f64::INFINITY;
    for k in order {
        let (x, y) = points[k];
        if y < best {
            // A point at the same cost as the last one but lower would have come first.
            if front.last().is_some_and(|&l| points[l].0 == x) {
                continue;
            }
            front.push(k);
            best = y;
        }
    }
    front
}

/// A point of a panel: one configuration that ran to its end.
#[derive(Clone, Debug)]
pub struct ParetoPoint {
    pub solver: &'static str,
    pub backend: BackendSelector,
    /// A backend on an emulated device (lavapipe): drawn, but not on the front.
    pub emulated: bool,
    pub wall_median_s: f64,
    pub wall_min_s: f64,
    pub wall_max_s: f64,
    pub error: f64,
}

/// One panel: the points of one scene against one error measure, and their front (of the
/// points on real devices: an emulated GPU's times say nothing about a GPU).
#[derive(Clone, Debug)]
pub struct ParetoPanel {
    pub title: String,
    pub y_label: &'static str,
    pub points: Vec<ParetoPoint>,
    /// Indices into `points`, by rising wall time.
    pub front: Vec<usize>,
}

impl ParetoPanel {
    fn new(title: &str, y_label: &'static str, rows: &[&Row], error: impl Fn(&Row) -> Option<f64>) -> ParetoPanel {
        let points: Vec<ParetoPoint> = rows
            .iter()
            .filter(|r| r.ok())
            .filter_map(|r| {
                let e = error(r).filter(|e| e.is_finite() && *e > 0.0)?;
                Some(ParetoPoint {
                    solver: r.config.solver,
                    backend: r.config.backend,
                    emulated: r.emulated,
                    wall_median_s: r.wall_median_s,
                    wall_min_s: r.wall_min_s,
                    wall_max_s: r.wall_max_s,
                    error: e,
                })
            })
            .filter(|p| p.wall_median_s > 0.0)
            .collect();
        let xy: Vec<(f64, f64)> = points
            .iter()
            .map(|p| {
                if p.emulated {
                    (f64::NAN, f64::NAN)
                } else {
                    (p.wall_median_s, p.error)
                }
            })
            .collect();
        ParetoPanel {
            title: title.to_string(),
            y_label,
            front: pareto_front(&xy),
            points,
        }
    }
}

impl BenchReport {
    /// The panels of pareto.png: the 2-D dam break by mean density error and by front
    /// error, the 3-D dam break by mean density error; the panels without points left out.
    pub fn panels(&self) -> Vec<ParetoPanel> {
        let of = |s: BenchScene| self.rows.iter().filter(|r| r.config.scene == s).collect::<Vec<_>>();
        let (d2, d3) = (of(BenchScene::DamBreak2d), of(BenchScene::DamBreak3d));
        let density = |r: &Row| Some(r.density_error_mean_percent);
        [
            ParetoPanel::new("2-D dam break: density error", "mean density error (%)", &d2, density),
            ParetoPanel::new(
                "2-D dam break: surge front",
                "front error, mean |Z - Z_ref|",
                &d2,
                |r| r.front_error,
            ),
            ParetoPanel::new("3-D dam break: density error", "mean density error (%)", &d3, density),
        ]
        .into_iter()
        .filter(|p| !p.points.is_empty())
        .collect()
    }
}

const PANEL_WIDTH: u32 = 760;
const HEIGHT: u32 = 600;
/// The legend strip under the panels.
const LEGEND_HEIGHT: u32 = 40;

/// A colour per solver; the shapes: wcsph a circle, iisph a triangle, dfsph a square.
fn colour(solver: &str) -> RGBColor {
    match solver {
        "wcsph" => RGBColor(230, 120, 0),
        "iisph" => RGBColor(0, 140, 70),
        _ => RGBColor(20, 60, 220),
    }
}

/// A tick label at 1, 2 and 5 times a power of ten (at every grid line with `all`, for an
/// axis shorter than a decade), with three significant digits at most and no trailing zeros.
fn tick(v: f64, all: bool) -> String {
    if v <= 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mantissa = v / 10f64.powf(v.log10().floor());
    if !all && ![1.0, 2.0, 5.0, 10.0].iter().any(|m| (mantissa - m).abs() < 1e-6) {
        return String::new();
    }
    let decimals = (2 - v.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The range of positive values for a log axis: down to a power of ten (plotters labels a
/// log axis from its first power of ten on), up by a quarter.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    // Just under the power of ten, or rounding starts the labels a decade later.
    let lo = 0.999 * 10f64.powf((lo / 1.05).log10().floor());
    (lo, (1.25 * hi).max(2.0 * lo))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error + 'static>>;

/// The solver's marker at a pixel of `area`: filled for cpu, hollow for gpu.
fn draw_marker(area: &Area<'_>, solver: &str, backend: BackendSelector, (x, y): (i32, i32)) -> DrawResult {
    let c = colour(solver);
    let s = if backend == BackendSelector::Gpu {
        c.stroke_width(2)
    } else {
        c.filled()
    };
    match solver {
        "wcsph" => area.draw(&Circle::new((x, y), 5, s))?,
        "iisph" => {
            let corners = vec![(x, y - 7), (x - 6, y + 4), (x + 6, y + 4), (x, y - 7)];
            if s.filled {
                area.draw(&Polygon::new(corners, s))?
            } else {
                area.draw(&PathElement::new(corners, s))?
            }
        }
        _ => area.draw(&Rectangle::new([(x - 5, y - 5), (x + 5, y + 5)], s))?,
    }
    Ok(())
}

/// pareto.png: the panels side by side, one legend under them.
pub fn plot_pareto(panels: &[ParetoPanel], path: &Path) -> Result<(), String> {
    register_fonts();
    let n = panels.len().max(1) as u32;
    let (w, h) = (PANEL_WIDTH * n, HEIGHT + LEGEND_HEIGHT);
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (top, legend) = root.split_vertically(HEIGHT);
        let areas = top.split_evenly((1, n as usize));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, &root).map_err(|e| e.to_string())?;
        }
        draw_legend(panels, &legend).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    write_png(path, w, h, &buffer)
}

/// The front, then each solver and backend that has points.
fn draw_legend(panels: &[ParetoPanel], area: &Area<'_>) -> DrawResult {
    let font = ("sans-serif", 15).into_font();
    let y = (LEGEND_HEIGHT / 2) as i32;
    let mut x = 70;
    area.draw(&PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(2)))?;
    area.draw(&Circle::new((x + 12, y), 10, BLACK.stroke_width(1)))?;
    area.draw(&Text::new("Pareto front (ringed)", (x + 32, y - 8), font.clone()))?;
    x += 230;
    for solver in super::SOLVERS {
        for backend in [BackendSelector::Cpu, BackendSelector::Gpu] {
            if !panels
                .iter()
                .flat_map(|p| &p.points)
                .any(|p| p.solver == solver && p.backend == backend)
            {
                continue;
            }
            draw_marker(area, solver, backend, (x, y))?;
            let label = format!("{solver} {backend}");
            area.draw(&Text::new(label, (x + 14, y - 8), font.clone()))?;
            x += 150;
        }
    }
    let emulated = panels.iter().flat_map(|p| &p.points).any(|p| p.emulated);
    let note = if emulated {
        "filled: cpu, hollow: gpu (emulated: not on the front); bars: min-max wall time of the runs"
    } else {
        "filled: cpu, hollow: gpu; bars: min-max wall time of the runs"
    };
    area.draw(&Text::new(note, (x + 20, y - 8), font))?;
    Ok(())
}

/// One panel; its markers are drawn in pixels on `root`, over the chart.
fn draw_panel(panel: &ParetoPanel, area: &Area<'_>, root: &Area<'_>) -> DrawResult {
    let (x0, x1) = log_range(panel.points.iter().flat_map(|p| [p.wall_min_s, p.wall_max_s]));
    let (y0, y1) = log_range(panel.points.iter().map(|p| p.error));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
    let (x_all, y_all) = (x1 / x0 < 5.0, y1 / y0 < 5.0);
    let (x_format, y_format) = (|v: &f64| tick(*v, x_all), |v: &f64| tick(*v, y_all));
    chart
        .configure_mesh()
        .x_desc("wall time (s), median of the runs")
        .y_desc(panel.y_label)
        .x_labels(30)
        .y_labels(30)
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(WHITE)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style(("sans-serif", 14))
        .draw()?;
    let at = |p: &ParetoPoint| (p.wall_median_s, p.error);
    // The spread bars and the front under the markers, a ring around each point of the front
    // (a front of one point has no line).
    chart.draw_series(panel.points.iter().map(|p| {
        PathElement::new(
            vec![(p.wall_min_s, p.error), (p.wall_max_s, p.error)],
            colour(p.solver).stroke_width(1),
        )
    }))?;
    let front: Vec<(f64, f64)> = panel.front.iter().map(|&k| at(&panel.points[k])).collect();
    chart.draw_series(LineSeries::new(front.iter().copied(), BLACK.stroke_width(2)))?;
    chart.draw_series(front.iter().map(|&p| Circle::new(p, 10, BLACK.stroke_width(1))))?;
    for p in &panel.points {
        draw_marker(root, p.solver, p.backend, chart.backend_coord(&at(p)))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks() {
        assert_eq!(tick(0.5, false), "0.5");
        assert_eq!(tick(20.0, false), "20");
        assert_eq!(tick(0.02, false), "0.02");
        assert_eq!(tick(0.03, false), "");
        assert_eq!(tick(0.03, true), "0.03");
        assert_eq!(tick(5000.0, false), "5000");
    }
}
