//! A PNG picture of the particles: an orthographic view onto the x-y plane (x right, y up),
//! each particle a filled disc coloured by a value through the viridis colour map, with a
//! colour bar and its range at the bottom.
//!
//! The view `[view_min, view_max]` (x and y; z is ignored) fills `width` pixels across and
//! `round(width * (y extent) / (x extent))` pixels down; a point `(x, y)` falls in pixel
//! column `floor((x - x_min) / (x_max - x_min) * width)` and row
//! `floor((y_max - y) / (y_max - y_min) * height)`, row 0 at the top. The colour bar is
//! added below those rows.

use super::{OutputError, invalid, write_atomic};
use crate::point_grid::PointGrid;
use std::path::Path;

/// Viridis (matplotlib's perceptually uniform map) at 16 evenly spaced stops.
const VIRIDIS: [[u8; 3]; 16] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x1a, 0x6c],
    [0x47, 0x2f, 0x7d],
    [0x41, 0x44, 0x87],
    [0x39, 0x56, 0x8c],
    [0x31, 0x68, 0x8e],
    [0x2a, 0x78, 0x8e],
    [0x23, 0x88, 0x8e],
    [0x1f, 0x98, 0x8b],
    [0x22, 0xa8, 0x84],
    [0x35, 0xb7, 0x79],
    [0x54, 0xc5, 0x68],
    [0x7a, 0xd1, 0x51],
    [0xa5, 0xdb, 0x36],
    [0xd2, 0xe2, 0x1b],
    [0xfd, 0xe7, 0x25],
];

const BACKGROUND: [u8; 3] = [255, 255, 255];
const TEXT: [u8; 3] = [0, 0, 0];
/// The colour of a particle whose value is NaN or infinite.
const NOT_FINITE: [u8; 3] = [0xe0, 0x1b, 0x24];
const MAX_SIDE: u32 = 16384;

/// The viridis colour at `t` in [0, 1] (clamped; NaN gives the colour at 0), linearly
/// interpolated between 16 stops.
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|k| (f64::from(a[k]) + (f64::from(b[k]) - f64::from(a[k])) * f).round() as u8)
}

/// Everything [`render_picture`] draws.
#[derive(Clone, Copy, Debug)]
pub struct Picture<'a> {
    /// 2 or 3.
    pub dim: u32,
    /// `dim` values per particle.
    pub positions: &'a [f64],
    /// One value per particle, mapped to colour.
    pub values: &'a [f64],
    /// The lower corner of the view (z unused).
    pub view_min: [f64; 3],
    /// The upper corner of the view (z unused).
    pub view_max: [f64; 3],
    /// The picture's width in pixels (the height follows from the view's aspect ratio).
    pub width: u32,
    /// The particles' radius in world units; `None` estimates it as half the median
    /// distance between nearest neighbours. A disc covers at least one pixel.
    pub radius: Option<f64>,
    /// One radius per particle in world units (adaptive scenes: particles of different
    /// sizes); when given, it replaces `radius`.
    pub radii: Option<&'a [f64]>,
    /// The values mapped to the two ends of the colour map; `None` takes the 1st and the
    /// 99th percentile of the finite values.
    pub range: Option<(f64, f64)>,
    /// Draw a colour bar with the range's two ends below the view.
    pub colour_bar: bool,
}

/// Renders `positions` (`dim` values per particle) seen along -z onto the view's x-y
/// rectangle, `width` pixels wide, each particle coloured by its value in `values` between
/// the 1st and the 99th percentile, with a colour bar, to a PNG file. The particle radius is
/// estimated from the spacing of the particles; [`render_picture`] takes it, and more.
pub fn render_png(
    path: impl AsRef<Path>,
    dim: u32,
    positions: &[f64],
    values: &[f64],
    view_min: [f64; 3],
    view_max: [f64; 3],
    width: u32,
) -> Result<(), OutputError> {
    render_picture(
        path,
        &Picture {
            dim,
            positions,
            values,
            view_min,
            view_max,
            width,
            radius: None,
            radii: None,
            range: None,
            colour_bar: true,
        },
    )
}

/// Renders `picture` to a PNG file.
pub fn render_picture(path: impl AsRef<Path>, picture: &Picture) -> Result<(), OutputError> {
    let path = path.as_ref();
    let image = picture.render().map_err(|message| invalid(path, message))?;
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, image.width, image.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .map_err(|e| invalid(path, format!("PNG encoding failed: {e}")))?;
        writer
            .write_image_data(&image.rgb)
            .map_err(|e| invalid(path, format!("PNG encoding failed: {e}")))?;
        writer
            .finish()
            .map_err(|e| invalid(path, format!("PNG encoding failed: {e}")))?;
    }
    write_atomic(path, &bytes, false)
}

struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn set(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }
}

impl Picture<'_> {
    fn render(&self) -> Result<Image, String> {
        let d = match self.dim {
            2 | 3 => self.dim as usize,
            other => return Err(format!("dimension {other} is not supported (2 or 3)")),
        };
        if !self.positions.len().is_multiple_of(d) {
            return Err(format!(
                "{} position values are not a multiple of the dimension {d}",
                self.positions.len()
            ));
        }
        let n = self.positions.len() / d;
        if self.values.len() != n {
            return Err(format!("{} values were given for {n} particles", self.values.len()));
        }
        let (x0, y0, x1, y1) = (self.view_min[0], self.view_min[1], self.view_max[0], self.view_max[1]);
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite() && x1 > x0 && y1 > y0) {
            return Err(format!(
                "the view [{x0}, {x1}] x [{y0}, {y1}] is empty or not finite (its upper corner must lie above and right of the lower)"
            ));
        }
        if self.width == 0 || self.width > MAX_SIDE {
            return Err(format!("picture width {} is not in 1..={MAX_SIDE}", self.width));
        }
        let height = (f64::from(self.width) * (y1 - y0) / (x1 - x0)).round();
        if height.is_nan() || height > f64::from(MAX_SIDE) {
            return Err(format!(
                "the view's aspect ratio gives a picture {height} pixels high, more than {MAX_SIDE}"
            ));
        }
        let view_height = (height as u32).max(1);
        let radius = match self.radius {
            Some(r) if r.is_finite() && r >= 0.0 => r,
            Some(r) => return Err(format!("particle radius {r} is not a finite non-negative number")),
            None => estimate_radius(self.positions, d),
        };
        if let Some(r) = self.radii {
            if r.len() != n {
                return Err(format!("{} radii were given for {n} particles", r.len()));
            }
            if let Some(bad) = r.iter().find(|r| !(r.is_finite() && **r >= 0.0)) {
                return Err(format!("particle radius {bad} is not a finite non-negative number"));
            }
        }
        let (lo, hi) = match self.range {
            Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => (lo, hi),
            Some((lo, hi)) => return Err(format!("colour range [{lo}, {hi}] is empty or not finite")),
            None => percentile_range(self.values),
        };

        // The colour bar: a gap, the bar, a gap, a row of labels, a gap.
        let scale = (self.width / 200).clamp(1, 4) as i64;
        let bar = (i64::from(view_height) / 20).clamp(4, 40);
        let label_rows = 5 * scale;
        let extra = if self.colour_bar {
            2 + bar + 2 + label_rows + 2
        } else {
            0
        };
        let total_height = u32::try_from(i64::from(view_height) + extra).map_err(|_| "picture too high")?;
        let mut image = Image {
            width: self.width,
            height: total_height,
            rgb: BACKGROUND
                .iter()
                .copied()
                .cycle()
                .take(3 * self.width as usize * total_height as usize)
                .collect(),
        };

        let sx = f64::from(self.width) / (x1 - x0);
        let sy = f64::from(view_height) / (y1 - y0);
        let r_px = radius * sx;
        let mut order: Vec<usize> = (0..n).collect();
        if d == 3 {
            // Back to front: the largest z (nearest the viewer on +z) is drawn last.
            order.sort_by(|&a, &b| self.positions[3 * a + 2].total_cmp(&self.positions[3 * b + 2]));
        }
        let view_rows = i64::from(view_height);
        for i in order {
            let p = &self.positions[d * i..d * i + d];
            if !p.iter().all(|x| x.is_finite()) {
                continue;
            }
            let v = self.values[i];
            let colour = if !v.is_finite() {
                NOT_FINITE
            } else if hi > lo {
                viridis((v - lo) / (hi - lo))
            } else {
                viridis(0.5)
            };
            let r_px = self.radii.map_or(r_px, |r| r[i] * sx);
            let cx = (p[0] - x0) * sx;
            let cy = (y1 - p[1]) * sy;
            if cx < -r_px - 1.0
                || cy < -r_px - 1.0
                || cx > f64::from(self.width) + r_px + 1.0
                || cy > view_rows as f64 + r_px + 1.0
            {
                continue;
            }
            let (pi, pj) = (cx.floor() as i64, cy.floor() as i64);
            let (i0, i1) = ((cx - r_px).floor() as i64, (cx + r_px).floor() as i64);
            let (j0, j1) = ((cy - r_px).floor() as i64, (cy + r_px).floor() as i64);
            for pyx in j0.max(0)..=j1.min(view_rows - 1) {
                for pxx in i0.max(0)..=i1.min(i64::from(self.width) - 1) {
                    let (dx, dy) = (pxx as f64 + 0.5 - cx, pyx as f64 + 0.5 - cy);
                    if dx * dx + dy * dy <= r_px * r_px || (pxx == pi && pyx == pj) {
                        image.set(pxx, pyx, colour);
                    }
                }
            }
        }

        if self.colour_bar {
            let top = view_rows + 2;
            let w = i64::from(self.width);
            for x in 0..w {
                let colour = viridis(if w > 1 { x as f64 / (w - 1) as f64 } else { 0.5 });
                for y in top..top + bar {
                    image.set(x, y, colour);
                }
            }
            let labels_top = top + bar + 2;
            let (lo_text, hi_text) = (label(lo), label(hi));
            let text_width = |s: &str| s.len() as i64 * 4 * scale - scale;
            if text_width(&lo_text) + text_width(&hi_text) + 4 * scale <= w {
                draw_text(&mut image, &lo_text, 0, labels_top, scale);
                draw_text(&mut image, &hi_text, w - text_width(&hi_text), labels_top, scale);
            }
        }
        Ok(image)
    }
}

/// The 1st and 99th percentile (nearest rank) of the finite values; (0, 1) without any.
fn percentile_range(values: &[f64]) -> (f64, f64) {
    let mut finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return (0.0, 1.0);
    }
    finite.sort_by(f64::total_cmp);
    let last = finite.len() - 1;
    let lo = finite[(0.01 * last as f64).floor() as usize];
    let hi = finite[(0.99 * last as f64).ceil() as usize];
    (lo, hi)
}

/// Half the median distance from a sample of particles to their nearest neighbour, found on
/// a grid sized from the bounding box; 0 with fewer than two distinct particles.
fn estimate_radius(positions: &[f64], d: usize) -> f64 {
    let points: Vec<&[f64]> = positions
        .chunks_exact(d)
        .filter(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    let n = points.len();
    if n < 2 {
        return 0.0;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &points {
        for k in 0..d {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extents: Vec<f64> = (0..d).map(|k| hi[k] - lo[k]).filter(|e| *e > 0.0).collect();
    if extents.is_empty() {
        return 0.0;
    }
    let volume: f64 = extents.iter().product();
    // Twice the spacing the particles would have if they filled their bounding box evenly,
    // so that a neighbour at about that spacing lies in an adjacent cell.
    let cell = 2.0 * (volume / n as f64).powf(1.0 / extents.len() as f64);
    if !(cell.is_finite() && cell > 0.0) {
        return 0.0;
    }
    let grid = PointGrid::new(points.iter().copied(), d, lo, cell);
    let stride = (n / 2000).max(1);
    let mut nearest = Vec::new();
    for i in (0..n).step_by(stride) {
        let mut best = f64::INFINITY;
        grid.for_each_near(points[i], |j| {
            let dist2: f64 = (0..d).map(|k| (points[i][k] - points[j][k]).powi(2)).sum();
            if dist2 > 0.0 && dist2 < best {
                best = dist2;
            }
        });
        if best.is_finite() {
            nearest.push(best.sqrt());
        }
    }
    if nearest.is_empty() {
        return 0.0;
    }
    let mid = nearest.len() / 2;
    let (_, median, _) = nearest.select_nth_unstable_by(mid, f64::total_cmp);
    0.5 * *median
}

/// A colour-bar label: about three significant digits.
fn label(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".to_string()
    } else if (1e-2..1e5).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.2e}")
    }
}

/// 3x5 pixel glyphs, one row of 3 bits per entry (bit 2 = left column).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b010, 0b010, 0b010],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        'e' => [0b000, 0b111, 0b111, 0b100, 0b111],
        'i' => [0b010, 0b000, 0b010, 0b010, 0b010],
        'n' => [0b000, 0b110, 0b101, 0b101, 0b101],
        'f' => [0b011, 0b100, 0b110, 0b100, 0b100],
        'N' => [0b101, 0b111, 0b111, 0b111, 0b101],
        'a' => [0b000, 0b011, 0b101, 0b101, 0b011],
        _ => [0b000; 5],
    }
}

fn draw_text(image: &mut Image, text: &str, left: i64, top: i64, scale: i64) {
    for (n, c) in text.chars().enumerate() {
        let g = glyph(c);
        let x0 = left + n as i64 * 4 * scale;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            image.set(x0 + col * scale + sx, top + row as i64 * scale + sy, TEXT);
                        }
                    }
                }
            }
        }
    }
}
