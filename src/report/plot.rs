//! Error against throughput, one point per accelerator.
//!
//! The figure has one panel per distinct `(scene, rays)` pair of the report,
//! in order of first appearance, two panels to a row. In a panel every
//! accelerator is one filled circle: x is the median throughput in Mrays/s
//! (linear, from 0) with a whisker from the minimum to the maximum, y is the
//! maximum relative t error on a log10 axis. Errors at or below `1e-12`
//! (including exact zeros) are drawn on the bottom decade, labelled `≤1e-12`.
//! A point's label is its accelerator name, followed by the share of rays with
//! a hit/miss disagreement or a wrong triangle when that share is not zero.
//! Colour tells the accelerator family (scalar BVH, packet BVH, grid, obvhs).
//!
//! The same figure is written as SVG ([`svg`]) or rasterized to PNG ([`png`])
//! with a small built-in bitmap font, so no font library is needed. Both come
//! from one list of shapes, so they agree on the layout.

use super::Row;
use std::fmt::Write as _;
use std::path::Path;

/// Width of one panel, in SVG user units.
const PANEL_W: f64 = 600.0;
/// Height of one panel, in SVG user units.
const PANEL_H: f64 = 420.0;
/// Height of the figure header that holds the legend.
const HEADER_H: f64 = 48.0;
/// Panels per row of the grid.
const COLS: usize = 2;
/// Margins between a panel's edge and its plot area.
const PLOT_L: f64 = 78.0;
const PLOT_R: f64 = 24.0;
const PLOT_T: f64 = 40.0;
const PLOT_B: f64 = 56.0;
/// Space kept inside the plot area above the top and below the bottom decade.
const INNER_PAD: f64 = 18.0;
/// Errors at or below this are drawn on the bottom of the log axis.
const LOG_FLOOR: f64 = 1e-12;
/// The bottom decade of the log axis, `log10(LOG_FLOOR)`.
const FLOOR_DECADE: i32 = -12;
/// Pixels per SVG user unit in the PNG.
const PNG_SCALE: u32 = 2;
/// Width of one character of a 10-unit font, used to place labels.
const CHAR_W: f64 = 6.0;
/// Marker radius.
const POINT_R: f64 = 4.0;
/// The largest PNG this module writes, in pixels.
const MAX_PIXELS: u64 = 256 << 20;

type Rgb = [u8; 3];

const WHITE: Rgb = [255, 255, 255];
const BLACK: Rgb = [0, 0, 0];
const TEXT: Rgb = [34, 34, 34];
const AXIS: Rgb = [68, 68, 68];
const GRID: Rgb = [225, 225, 225];
const MUTED: Rgb = [110, 110, 110];

/// Horizontal alignment of a text relative to its anchor point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// One drawing primitive, in SVG user units (y down, text at its baseline).
#[derive(Clone, Debug)]
enum Shape {
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<Rgb>,
        stroke: Option<Rgb>,
    },
    Line {
        x1: f64,
        y1: f64,
        x2: f64,
        y2: f64,
        color: Rgb,
        width: f64,
    },
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
        fill: Rgb,
        stroke: Rgb,
        /// Tooltip in the SVG.
        title: String,
    },
    Text {
        x: f64,
        y: f64,
        text: String,
        size: f64,
        anchor: Anchor,
        color: Rgb,
        bold: bool,
        /// Rotated a quarter turn counter-clockwise (reads bottom to top).
        vertical: bool,
    },
}

/// A laid-out figure.
struct Figure {
    width: f64,
    height: f64,
    shapes: Vec<Shape>,
}

impl Figure {
    fn text(&mut self, x: f64, y: f64, text: impl Into<String>, size: f64, anchor: Anchor) {
        self.shapes.push(Shape::Text {
            x,
            y,
            text: text.into(),
            size,
            anchor,
            color: TEXT,
            bold: false,
            vertical: false,
        });
    }

    fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, color: Rgb, width: f64) {
        self.shapes.push(Shape::Line {
            x1,
            y1,
            x2,
            y2,
            color,
            width,
        });
    }
}

/// Accelerator families, told apart by colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Family {
    Scalar,
    Packet,
    Grid,
    Obvhs,
}

impl Family {
    const ALL: [Family; 4] = [Family::Scalar, Family::Packet, Family::Grid, Family::Obvhs];

    fn of(name: &str) -> Self {
        if name.starts_with("obvhs-") {
            Family::Obvhs
        } else if name.starts_with("grid-") {
            Family::Grid
        } else if name.contains("packet") {
            Family::Packet
        } else {
            Family::Scalar
        }
    }

    /// Okabe–Ito colours, distinguishable with the common colour-vision
    /// deficiencies.
    fn color(self) -> Rgb {
        match self {
            Family::Scalar => [0, 114, 178],
            Family::Packet => [213, 94, 0],
            Family::Grid => [0, 158, 115],
            Family::Obvhs => [204, 121, 167],
        }
    }

    fn label(self) -> &'static str {
        match self {
            Family::Scalar => "scalar BVH",
            Family::Packet => "packet BVH",
            Family::Grid => "grid",
            Family::Obvhs => "obvhs",
        }
    }
}

/// The figure as a self-contained SVG document.
///
/// One panel per distinct `(scene, rays)` pair in order of first appearance,
/// two panels to a row, one legend for the figure. Rows whose median
/// throughput is not finite are left out; every other row is exactly one
/// `<circle>`. An empty `rows` gives a small SVG that says "no rows".
pub fn svg(rows: &[Row]) -> String {
    render_svg(&layout(rows))
}

/// The figure of [`svg`] rasterized to a PNG file at `path`, at two pixels
/// per SVG unit, with a built-in bitmap font.
///
/// The file is PNG whatever the extension of `path`. The error names the path.
pub fn png(rows: &[Row], path: &Path) -> Result<(), String> {
    let img = rasterize(&layout(rows))?;
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| format!("cannot write plot {}: {e}", path.display()))
}

/// Writes the figure to `path` as SVG or PNG, chosen by the extension
/// (`.svg` or `.png`, case-insensitive). Any other extension is an error that
/// names it.
pub fn write(rows: &[Row], path: &Path) -> Result<(), String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("svg") => std::fs::write(path, svg(rows))
            .map_err(|e| format!("cannot write plot {}: {e}", path.display())),
        Some("png") => png(rows, path),
        Some(other) => Err(format!(
            "unsupported plot extension '.{other}' in {} (use .svg or .png)",
            path.display()
        )),
        None => Err(format!(
            "plot path {} has no extension (use .svg or .png)",
            path.display()
        )),
    }
}

// ---------------------------------------------------------------------------
// Layout

/// Width and height of the figure for `panels` panels, in SVG units.
fn figure_size(panels: usize) -> (f64, f64) {
    if panels == 0 {
        return (400.0, 100.0);
    }
    let cols = panels.min(COLS);
    let grid_rows = panels.div_ceil(COLS);
    (cols as f64 * PANEL_W, HEADER_H + grid_rows as f64 * PANEL_H)
}

/// Rows grouped by `(scene, rays)`, in order of first appearance.
fn panels(rows: &[Row]) -> Vec<Vec<&Row>> {
    let mut keys: Vec<(&str, &str)> = Vec::new();
    let mut groups: Vec<Vec<&Row>> = Vec::new();
    for row in rows {
        let key = (row.scene.as_str(), row.rays.as_str());
        match keys.iter().position(|k| *k == key) {
            Some(i) => groups[i].push(row),
            None => {
                keys.push(key);
                groups.push(vec![row]);
            }
        }
    }
    groups
}

fn layout(rows: &[Row]) -> Figure {
    let groups = panels(rows);
    let (width, height) = figure_size(groups.len());
    let mut fig = Figure {
        width,
        height,
        shapes: vec![Shape::Rect {
            x: 0.0,
            y: 0.0,
            w: width,
            h: height,
            fill: Some(WHITE),
            stroke: None,
        }],
    };
    if groups.is_empty() {
        fig.text(
            width / 2.0,
            height / 2.0 + 5.0,
            "no rows",
            14.0,
            Anchor::Middle,
        );
        return fig;
    }
    legend(&mut fig, rows);
    for (i, group) in groups.iter().enumerate() {
        let ox = (i % COLS) as f64 * PANEL_W;
        let oy = HEADER_H + (i / COLS) as f64 * PANEL_H;
        panel(&mut fig, group, ox, oy);
    }
    fig
}

fn legend(fig: &mut Figure, rows: &[Row]) {
    let mut x = 14.0;
    for family in Family::ALL {
        if !rows.iter().any(|r| Family::of(&r.accelerator) == family) {
            continue;
        }
        fig.shapes.push(Shape::Rect {
            x,
            y: 10.0,
            w: 11.0,
            h: 11.0,
            fill: Some(family.color()),
            stroke: None,
        });
        fig.text(x + 16.0, 20.0, family.label(), 12.0, Anchor::Start);
        x += 16.0 + text_width(family.label(), 12.0) + 22.0;
    }
    fig.shapes.push(Shape::Text {
        x: 14.0,
        y: 39.0,
        text: "(x%) after a name: share of rays with a hit/miss disagreement or a wrong triangle"
            .to_string(),
        size: 11.0,
        anchor: Anchor::Start,
        color: MUTED,
        bold: false,
        vertical: false,
    });
}

/// Where a point's y comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
enum YValue {
    /// A finite error, already clamped below at [`LOG_FLOOR`].
    Finite(f64),
    /// NaN or infinite: drawn at the top of the axis and said so in the label.
    Pinned,
}

struct Point<'a> {
    row: &'a Row,
    median: f64,
    whisker: Option<(f64, f64)>,
    y: YValue,
}

impl<'a> Point<'a> {
    /// `None` when the median throughput is not finite.
    fn new(row: &'a Row) -> Option<Self> {
        if !row.mrays_median.is_finite() {
            return None;
        }
        let median = row.mrays_median.max(0.0);
        let lo = finite_or(row.mrays_min, median).max(0.0);
        let hi = finite_or(row.mrays_max, median).max(0.0);
        let (lo, hi) = (lo.min(hi).min(median), hi.max(lo).max(median));
        let whisker = (hi > lo).then_some((lo, hi));
        let y = if row.t_err_max.is_finite() {
            YValue::Finite(row.t_err_max.max(LOG_FLOOR))
        } else {
            YValue::Pinned
        };
        Some(Point {
            row,
            median,
            whisker,
            y,
        })
    }

    fn label(&self) -> String {
        let mut s = self.row.accelerator.clone();
        let share = self.row.hitmiss_disagree + self.row.wrong_triangle;
        if share.is_finite() && share > 0.0 {
            let _ = write!(s, " ({})", percent(share));
        } else if share.is_nan() {
            s.push_str(" (?%)");
        }
        if !self.row.t_err_max.is_finite() {
            let _ = write!(s, " t err {}", self.row.t_err_max);
        }
        s
    }

    fn tooltip(&self) -> String {
        let r = self.row;
        format!(
            "{}: {} Mrays/s (min {}, max {}), max t error {:e}, mean t error {:e}, \
             hit/miss {}, wrong triangle {}",
            r.accelerator,
            r.mrays_median,
            r.mrays_min,
            r.mrays_max,
            r.t_err_max,
            r.t_err_mean,
            percent(r.hitmiss_disagree),
            percent(r.wrong_triangle)
        )
    }
}

fn finite_or(v: f64, fallback: f64) -> f64 {
    if v.is_finite() { v } else { fallback }
}

/// A share of rays as a percentage with a sensible number of digits.
fn percent(share: f64) -> String {
    let p = share * 100.0;
    if !p.is_finite() {
        format!("{p}%")
    } else if p == 0.0 {
        "0%".to_string()
    } else if p.abs() >= 10.0 {
        format!("{p:.0}%")
    } else if p.abs() >= 0.1 {
        format!("{p:.2}%")
    } else if p.abs() >= 0.001 {
        format!("{p:.4}%")
    } else {
        format!("{p:.0e}%")
    }
}

/// A nice axis maximum strictly above `max` and its tick step (five or so
/// ticks). Non-positive or non-finite maxima give the axis `0..1`.
fn nice_axis(max: f64) -> (f64, f64) {
    let max = if max.is_finite() && max > 0.0 {
        max
    } else {
        1.0 / 1.05
    };
    let mut target = max * 1.05;
    if !target.is_finite() {
        target = max;
    }
    let raw = target / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * (1.0 - 1e-12))
        .unwrap_or(10.0 * mag);
    let n = (target / step).ceil().max(1.0);
    let top = n * step;
    if top.is_finite() && top > max {
        (top, step)
    } else {
        (target, target / 5.0)
    }
}

/// `v` formatted with as many decimals as the tick step needs.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = (0..=9)
        .find(|d| {
            let p = 10f64.powi(*d);
            ((step * p).round() - step * p).abs() < 1e-6 * (step * p).max(1.0)
        })
        .unwrap_or(9) as usize;
    format!("{v:.decimals$}")
}

/// The decade range `(lo, hi)`, `lo < hi`, that holds every finite error.
fn decades(points: &[Point]) -> (i32, i32) {
    let mut min = f64::INFINITY;
    let mut max = f64::NEG_INFINITY;
    for p in points {
        if let YValue::Finite(v) = p.y {
            min = min.min(v);
            max = max.max(v);
        }
    }
    if !(min <= max) {
        return (FLOOR_DECADE, 0);
    }
    // The small slack keeps exact powers of ten on their own decade.
    let lo = (min.log10() + 1e-9).floor().clamp(-400.0, 400.0) as i32;
    let hi = (max.log10() - 1e-9).ceil().clamp(-400.0, 400.0) as i32;
    let lo = lo.max(FLOOR_DECADE);
    (lo, hi.max(lo + 1))
}

/// The y of error `v` on a log axis over decades `lo..hi` drawn between
/// `top` and `bottom` (y grows downwards, so larger errors are higher up).
/// Values are clamped to the axis; NaN maps to the top.
fn log_y(v: f64, lo: i32, hi: i32, top: f64, bottom: f64) -> f64 {
    let (lo, hi) = (lo as f64, (hi.max(lo + 1)) as f64);
    let l = if v > 0.0 {
        v.log10()
    } else {
        f64::NEG_INFINITY
    };
    let l = if v.is_nan() { hi } else { l.clamp(lo, hi) };
    let inner_top = top + INNER_PAD;
    let inner_bottom = bottom - INNER_PAD;
    inner_bottom - (l - lo) / (hi - lo) * (inner_bottom - inner_top)
}

/// The x of throughput `v` on a linear axis `0..max` drawn between `left`
/// and `right`.
fn lin_x(v: f64, max: f64, left: f64, right: f64) -> f64 {
    let f = if max > 0.0 {
        (v / max).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let f = if f.is_nan() { 0.0 } else { f };
    left + f * (right - left)
}

fn decade_label(d: i32, lo: i32) -> String {
    match d {
        _ if d == lo && lo == FLOOR_DECADE => format!("\u{2264}1e{FLOOR_DECADE}"),
        0 => "1".to_string(),
        1 => "10".to_string(),
        _ => format!("1e{d}"),
    }
}

/// The distinct values of `f` over `rows`, in order, joined with `/`.
fn distinct(rows: &[&Row], f: impl Fn(&Row) -> String) -> String {
    let mut seen: Vec<String> = Vec::new();
    for r in rows {
        let v = f(r);
        if !seen.contains(&v) {
            seen.push(v);
        }
    }
    seen.join("/")
}

fn panel_title(rows: &[&Row]) -> String {
    let first = rows[0];
    let isa = distinct(rows, |r| r.isa.clone());
    let threads = distinct(rows, |r| r.threads.to_string());
    let unit = if threads == "1" { "thread" } else { "threads" };
    format!(
        "{} \u{2014} {} ({isa}, {threads} {unit})",
        first.scene, first.rays
    )
}

/// Estimated width of `s` in a font of `size` units.
fn text_width(s: &str, size: f64) -> f64 {
    s.chars().count() as f64 * CHAR_W * size / 10.0
}

/// `s` shortened with "..." to at most `max` characters.
fn truncate(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(max.saturating_sub(3)).collect();
        t.push_str("...");
        t
    }
}

fn panel(fig: &mut Figure, rows: &[&Row], ox: f64, oy: f64) {
    let left = ox + PLOT_L;
    let right = ox + PANEL_W - PLOT_R;
    let top = oy + PLOT_T;
    let bottom = oy + PANEL_H - PLOT_B;

    let title_size = 14.0;
    let max_chars = ((PANEL_W - 16.0) / (CHAR_W * 1.5 * title_size / 10.0)) as usize;
    fig.shapes.push(Shape::Text {
        x: ox + PANEL_W / 2.0,
        y: oy + 24.0,
        text: truncate(&panel_title(rows), max_chars),
        size: title_size,
        anchor: Anchor::Middle,
        color: BLACK,
        bold: true,
        vertical: false,
    });

    let points: Vec<Point> = rows.iter().filter_map(|r| Point::new(r)).collect();
    let x_data_max = points
        .iter()
        .map(|p| p.whisker.map_or(p.median, |(_, hi)| hi).max(p.median))
        .fold(0.0, f64::max);
    let (x_max, x_step) = nice_axis(x_data_max);
    let (lo, hi) = decades(&points);
    let x_of = |v: f64| lin_x(v, x_max, left, right);
    let y_of = |p: &Point| match p.y {
        YValue::Finite(v) => log_y(v, lo, hi, top, bottom),
        YValue::Pinned => top + INNER_PAD,
    };

    // Grid and ticks.
    let n_x = (x_max / x_step).round().clamp(1.0, 50.0) as usize;
    for k in 0..=n_x {
        let v = k as f64 * x_step;
        let x = x_of(v);
        if k > 0 {
            fig.line(x, top, x, bottom, GRID, 1.0);
        }
        fig.line(x, bottom, x, bottom + 4.0, AXIS, 1.0);
        fig.text(
            x,
            bottom + 17.0,
            tick_label(v, x_step),
            10.0,
            Anchor::Middle,
        );
    }
    let stride = ((hi - lo) as usize).div_ceil(12).max(1);
    for d in lo..=hi {
        let y = log_y(10f64.powi(d), lo, hi, top, bottom);
        fig.line(left, y, right, y, GRID, 1.0);
        if ((d - lo) as usize).is_multiple_of(stride) || d == hi {
            fig.line(left - 4.0, y, left, y, AXIS, 1.0);
            fig.text(left - 7.0, y + 3.5, decade_label(d, lo), 10.0, Anchor::End);
        }
    }
    fig.shapes.push(Shape::Rect {
        x: left,
        y: top,
        w: right - left,
        h: bottom - top,
        fill: None,
        stroke: Some(AXIS),
    });

    // Axis titles.
    fig.text(
        (left + right) / 2.0,
        bottom + 40.0,
        "Mrays/s (median, min\u{2013}max)",
        12.0,
        Anchor::Middle,
    );
    fig.shapes.push(Shape::Text {
        x: ox + 18.0,
        y: (top + bottom) / 2.0,
        text: "max relative t error".to_string(),
        size: 12.0,
        anchor: Anchor::Middle,
        color: TEXT,
        bold: false,
        vertical: true,
    });

    if points.is_empty() {
        fig.text(
            (left + right) / 2.0,
            (top + bottom) / 2.0,
            "no finite throughput",
            12.0,
            Anchor::Middle,
        );
        return;
    }

    // Whiskers under the markers, labels over them.
    for p in &points {
        if let Some((lo_x, hi_x)) = p.whisker {
            let color = Family::of(&p.row.accelerator).color();
            let (x1, x2, y) = (x_of(lo_x), x_of(hi_x), y_of(p));
            fig.line(x1, y, x2, y, color, 1.5);
            fig.line(x1, y - 4.0, x1, y + 4.0, color, 1.5);
            fig.line(x2, y - 4.0, x2, y + 4.0, color, 1.5);
        }
    }
    for p in &points {
        fig.shapes.push(Shape::Circle {
            cx: x_of(p.median),
            cy: y_of(p),
            r: POINT_R,
            fill: Family::of(&p.row.accelerator).color(),
            stroke: WHITE,
            title: p.tooltip(),
        });
    }
    // Labels alternate above and below their markers, in order along the
    // axes; a label that would print over an earlier one or over a marker
    // moves to the other side or further out.
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        let (pa, pb) = (&points[a], &points[b]);
        (y_of(pa), x_of(pa.median))
            .partial_cmp(&(y_of(pb), x_of(pb.median)))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let area = Bounds {
        x0: left + 1.0,
        y0: top + 1.0,
        x1: right - 1.0,
        y1: bottom - 1.0,
    };
    let mut taken: Vec<Bounds> = points
        .iter()
        .map(|p| {
            let (x, y) = (x_of(p.median), y_of(p));
            let r = POINT_R + 1.0;
            Bounds {
                x0: x - r,
                y0: y - r,
                x1: x + r,
                y1: y + r,
            }
        })
        .collect();
    for (i, &k) in order.iter().enumerate() {
        let p = &points[k];
        let (x, y) = (x_of(p.median), y_of(p));
        let text = p.label();
        let (tx, ty, anchor, bounds) = place_label(x, y, &text, i % 2 == 1, &area, &taken);
        taken.push(bounds);
        if (ty - y).abs() > 14.0 {
            // Moved out: a leader line from the marker to the label's edge.
            let (ly, my) = if ty > y {
                (bounds.y0, y + POINT_R)
            } else {
                (bounds.y1, y - POINT_R)
            };
            fig.line(x, my, tx, ly, MUTED, 0.5);
        }
        fig.text(tx, ty, text, 10.0, anchor);
    }
}

/// An axis-aligned box in SVG units.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Bounds {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Bounds {
    fn overlaps(&self, o: &Bounds) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    fn inside(&self, o: &Bounds) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }
}

/// Where the label of the marker at `(x, y)` goes: the first of a few
/// positions (beside the marker above or below, `below_first` choosing which
/// is tried first, then right or left of it, then further out) that stays in
/// `area` and clears `taken`. Returns the anchor point, the alignment and the
/// box the label covers.
fn place_label(
    x: f64,
    y: f64,
    text: &str,
    below_first: bool,
    area: &Bounds,
    taken: &[Bounds],
) -> (f64, f64, Anchor, Bounds) {
    let w = text_width(text, 10.0);
    let candidate = |right_side: bool, below: bool, k: f64| {
        let ty = if below {
            y + 13.0 + 11.0 * k
        } else {
            y - 6.0 - 11.0 * k
        };
        let (tx, anchor, x0) = if right_side {
            (x + 6.0, Anchor::Start, x + 6.0)
        } else {
            (x - 6.0, Anchor::End, x - 6.0 - w)
        };
        let bounds = Bounds {
            x0,
            y0: ty - 8.0,
            x1: x0 + w,
            y1: ty + 2.5,
        };
        (tx, ty, anchor, bounds)
    };
    let mut first = None;
    for k in 0..5 {
        for right_side in [true, false] {
            for below in [below_first, !below_first] {
                let c = candidate(right_side, below, k as f64);
                if !c.3.inside(area) {
                    continue;
                }
                if !taken.iter().any(|t| t.overlaps(&c.3)) {
                    return c;
                }
                first.get_or_insert(c);
            }
        }
    }
    // Nowhere free: the nearest position inside the plot, else beside the
    // marker whatever it covers.
    first.unwrap_or_else(|| candidate(x + 6.0 + w <= area.x1, y - 14.0 < area.y0, 0.0))
}

// ---------------------------------------------------------------------------
// SVG

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Characters XML 1.0 does not allow at all.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push('?'),
            c => out.push(c),
        }
    }
    out
}

fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn paint(c: Option<Rgb>) -> String {
    c.map_or_else(|| "none".to_string(), hex)
}

fn render_svg(fig: &Figure) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Helvetica, Arial, sans-serif">"#,
        w = fig.width,
        h = fig.height
    );
    for shape in &fig.shapes {
        match shape {
            Shape::Rect {
                x,
                y,
                w,
                h,
                fill,
                stroke,
            } => {
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{}" stroke="{}"/>"#,
                    paint(*fill),
                    paint(*stroke)
                );
            }
            Shape::Line {
                x1,
                y1,
                x2,
                y2,
                color,
                width,
            } => {
                let _ = writeln!(
                    s,
                    r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{}" stroke-width="{width}"/>"#,
                    hex(*color)
                );
            }
            Shape::Circle {
                cx,
                cy,
                r,
                fill,
                stroke,
                title,
            } => {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="{r}" fill="{}" stroke="{}" stroke-width="1"><title>{}</title></circle>"#,
                    hex(*fill),
                    hex(*stroke),
                    escape(title)
                );
            }
            Shape::Text {
                x,
                y,
                text,
                size,
                anchor,
                color,
                bold,
                vertical,
            } => {
                let anchor = match anchor {
                    Anchor::Start => "start",
                    Anchor::Middle => "middle",
                    Anchor::End => "end",
                };
                let weight = if *bold { r#" font-weight="bold""# } else { "" };
                let rotate = if *vertical {
                    format!(r#" transform="rotate(-90 {x:.1} {y:.1})""#)
                } else {
                    String::new()
                };
                let _ = writeln!(
                    s,
                    r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}" fill="{}" text-anchor="{anchor}"{weight}{rotate}>{}</text>"#,
                    hex(*color),
                    escape(text)
                );
            }
        }
    }
    s.push_str("</svg>\n");
    s
}

// ---------------------------------------------------------------------------
// PNG

/// Pixel size of the PNG for `rows`.
#[cfg(test)]
fn png_size(rows: &[Row]) -> (u32, u32) {
    let (w, h) = figure_size(panels(rows).len());
    (w as u32 * PNG_SCALE, h as u32 * PNG_SCALE)
}

struct Canvas {
    img: image::RgbImage,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && x < self.img.width() as i64 && y < self.img.height() as i64 {
            self.img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    }

    fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        let (w, h) = (self.img.width() as i64, self.img.height() as i64);
        for y in y0.max(0)..y1.min(h) {
            for x in x0.max(0)..x1.min(w) {
                self.img.put_pixel(x as u32, y as u32, image::Rgb(c));
            }
        }
    }

    /// A Bresenham line drawn with a square brush `width` pixels wide.
    fn line(&mut self, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: Rgb, width: i64) {
        let lo = -(width - 1) / 2;
        let hi = lo + width;
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        loop {
            self.fill_rect(x + lo, y + lo, x + hi, y + hi, c);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Text with its baseline at `y`, in glyph cells of `6·scale` pixels.
    #[allow(clippy::too_many_arguments)]
    fn text(
        &mut self,
        x: i64,
        y: i64,
        text: &str,
        scale: i64,
        anchor: Anchor,
        c: Rgb,
        bold: bool,
        vertical: bool,
    ) {
        let glyphs: Vec<[u8; 9]> = text.chars().flat_map(glyphs).collect();
        let width = (glyphs.len() as i64 * 6 - 1).max(0) * scale;
        let start = match anchor {
            Anchor::Start => 0,
            Anchor::Middle => -width / 2,
            Anchor::End => -width,
        };
        for (i, rows) in glyphs.iter().enumerate() {
            for (row, bits) in rows.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0b10000 >> col) == 0 {
                        continue;
                    }
                    // Along the text and down from the baseline, in pixels.
                    let u = start + (i as i64 * 6 + col) * scale;
                    let v = (row as i64 - 7) * scale;
                    let extra = if bold { 1 } else { 0 };
                    for du in 0..scale + extra {
                        for dv in 0..scale {
                            if vertical {
                                self.put(x + v + dv, y - u - du, c);
                            } else {
                                self.put(x + u + du, y + v + dv, c);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn rasterize(fig: &Figure) -> Result<image::RgbImage, String> {
    let s = PNG_SCALE as f64;
    let (w, h) = (
        (fig.width * s).round() as u32,
        (fig.height * s).round() as u32,
    );
    if w as u64 * h as u64 > MAX_PIXELS {
        return Err(format!("plot of {w}x{h} pixels is too large for a PNG"));
    }
    let mut canvas = Canvas {
        img: image::RgbImage::from_pixel(w, h, image::Rgb(WHITE)),
    };
    let px = |v: f64| (v * s).round() as i64;
    for shape in &fig.shapes {
        match *shape {
            Shape::Rect {
                x,
                y,
                w,
                h,
                fill,
                stroke,
            } => {
                let (x0, y0, x1, y1) = (px(x), px(y), px(x + w), px(y + h));
                if let Some(c) = fill {
                    canvas.fill_rect(x0, y0, x1, y1, c);
                }
                if let Some(c) = stroke {
                    let t = PNG_SCALE as i64;
                    canvas.fill_rect(x0, y0, x1, y0 + t, c);
                    canvas.fill_rect(x0, y1 - t, x1, y1, c);
                    canvas.fill_rect(x0, y0, x0 + t, y1, c);
                    canvas.fill_rect(x1 - t, y0, x1, y1, c);
                }
            }
            Shape::Line {
                x1,
                y1,
                x2,
                y2,
                color,
                width,
            } => {
                let width = ((width * s).round() as i64).max(1);
                canvas.line((px(x1), px(y1)), (px(x2), px(y2)), color, width);
            }
            Shape::Circle {
                cx,
                cy,
                r,
                fill,
                stroke,
                ..
            } => {
                canvas.disc(cx * s, cy * s, (r + 0.75) * s, stroke);
                canvas.disc(cx * s, cy * s, r * s, fill);
            }
            Shape::Text {
                x,
                y,
                ref text,
                size,
                anchor,
                color,
                bold,
                vertical,
            } => {
                let scale = ((size * s / 10.0).round() as i64).max(1);
                canvas.text(px(x), px(y), text, scale, anchor, color, bold, vertical);
            }
        }
    }
    Ok(canvas.img)
}

// ---------------------------------------------------------------------------
// Bitmap font

/// The glyphs that draw `c`: usually one, several for characters spelled out
/// (`≤` as a single glyph, `…` as three dots).
fn glyphs(c: char) -> Vec<[u8; 9]> {
    match c {
        '\u{2026}' => vec![glyph('.'); 3],
        '\u{2013}' | '\u{2014}' | '\u{2212}' => vec![glyph('\u{2014}')],
        '\t' => vec![glyph(' ')],
        _ => vec![glyph(c)],
    }
}

/// The 5×9 bitmap of `c`: rows top to bottom, bit 4 the leftmost column. Rows
/// 0–6 hold capitals and digits (the baseline is under row 6), rows 7–8 the
/// descenders. Characters without a glyph draw as a hollow box.
fn glyph(c: char) -> [u8; 9] {
    let pattern = glyph_pattern(c).unwrap_or("#####|#...#|#...#|#...#|#...#|#...#|#####");
    let mut rows = [0u8; 9];
    for (row, line) in rows.iter_mut().zip(pattern.split('|')) {
        *row = line
            .bytes()
            .fold(0, |acc, b| (acc << 1) | u8::from(b == b'#'));
    }
    rows
}

/// Glyph rows as `#`/`.` patterns separated by `|`; 7 rows, or up to 9
/// with descenders.
fn glyph_pattern(c: char) -> Option<&'static str> {
    Some(match c {
        ' ' => ".....|.....|.....|.....|.....|.....|.....",
        '0' => ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
        '1' => "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
        '2' => ".###.|#...#|....#|...#.|..#..|.#...|#####",
        '3' => "#####|...#.|..#..|...#.|....#|#...#|.###.",
        '4' => "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.",
        '5' => "#####|#....|####.|....#|....#|#...#|.###.",
        '6' => "..##.|.#...|#....|####.|#...#|#...#|.###.",
        '7' => "#####|....#|...#.|..#..|.#...|.#...|.#...",
        '8' => ".###.|#...#|#...#|.###.|#...#|#...#|.###.",
        '9' => ".###.|#...#|#...#|.####|....#|...#.|.##..",
        'a' => ".....|.....|.###.|....#|.####|#...#|.####",
        'b' => "#....|#....|#.##.|##..#|#...#|#...#|####.",
        'c' => ".....|.....|.###.|#....|#....|#...#|.###.",
        'd' => "....#|....#|.##.#|#..##|#...#|#...#|.####",
        'e' => ".....|.....|.###.|#...#|#####|#....|.###.",
        'f' => "..##.|.#..#|.#...|###..|.#...|.#...|.#...",
        'g' => ".....|.....|.####|#...#|#...#|#...#|.####|....#|.###.",
        'h' => "#....|#....|#.##.|##..#|#...#|#...#|#...#",
        'i' => "..#..|.....|.##..|..#..|..#..|..#..|.###.",
        'j' => "...#.|.....|..##.|...#.|...#.|...#.|...#.|#..#.|.##..",
        'k' => "#....|#....|#..#.|#.#..|##...|#.#..|#..#.",
        'l' => ".##..|..#..|..#..|..#..|..#..|..#..|.###.",
        'm' => ".....|.....|##.#.|#.#.#|#.#.#|#.#.#|#.#.#",
        'n' => ".....|.....|#.##.|##..#|#...#|#...#|#...#",
        'o' => ".....|.....|.###.|#...#|#...#|#...#|.###.",
        'p' => ".....|.....|####.|#...#|#...#|#...#|####.|#....|#....",
        'q' => ".....|.....|.####|#...#|#...#|#...#|.####|....#|....#",
        'r' => ".....|.....|#.##.|##..#|#....|#....|#....",
        's' => ".....|.....|.####|#....|.###.|....#|####.",
        't' => ".#...|.#...|###..|.#...|.#...|.#..#|..##.",
        'u' => ".....|.....|#...#|#...#|#...#|#..##|.##.#",
        'v' => ".....|.....|#...#|#...#|.#.#.|.#.#.|..#..",
        'w' => ".....|.....|#...#|#...#|#.#.#|#.#.#|.#.#.",
        'x' => ".....|.....|#...#|.#.#.|..#..|.#.#.|#...#",
        'y' => ".....|.....|#...#|#...#|#...#|#...#|.####|....#|.###.",
        'z' => ".....|.....|#####|...#.|..#..|.#...|#####",
        'A' => ".###.|#...#|#...#|#####|#...#|#...#|#...#",
        'B' => "####.|#...#|#...#|####.|#...#|#...#|####.",
        'C' => ".###.|#...#|#....|#....|#....|#...#|.###.",
        'D' => "###..|#..#.|#...#|#...#|#...#|#..#.|###..",
        'E' => "#####|#....|#....|####.|#....|#....|#####",
        'F' => "#####|#....|#....|####.|#....|#....|#....",
        'G' => ".###.|#...#|#....|#.###|#...#|#...#|.####",
        'H' => "#...#|#...#|#...#|#####|#...#|#...#|#...#",
        'I' => ".###.|..#..|..#..|..#..|..#..|..#..|.###.",
        'J' => "..###|...#.|...#.|...#.|...#.|#..#.|.##..",
        'K' => "#...#|#..#.|#.#..|##...|#.#..|#..#.|#...#",
        'L' => "#....|#....|#....|#....|#....|#....|#####",
        'M' => "#...#|##.##|#.#.#|#.#.#|#...#|#...#|#...#",
        'N' => "#...#|#...#|##..#|#.#.#|#..##|#...#|#...#",
        'O' => ".###.|#...#|#...#|#...#|#...#|#...#|.###.",
        'P' => "####.|#...#|#...#|####.|#....|#....|#....",
        'Q' => ".###.|#...#|#...#|#...#|#.#.#|#..#.|.##.#",
        'R' => "####.|#...#|#...#|####.|#.#..|#..#.|#...#",
        'S' => ".####|#....|#....|.###.|....#|....#|####.",
        'T' => "#####|..#..|..#..|..#..|..#..|..#..|..#..",
        'U' => "#...#|#...#|#...#|#...#|#...#|#...#|.###.",
        'V' => "#...#|#...#|#...#|#...#|#...#|.#.#.|..#..",
        'W' => "#...#|#...#|#...#|#.#.#|#.#.#|#.#.#|.#.#.",
        'X' => "#...#|#...#|.#.#.|..#..|.#.#.|#...#|#...#",
        'Y' => "#...#|#...#|.#.#.|..#..|..#..|..#..|..#..",
        'Z' => "#####|....#|...#.|..#..|.#...|#....|#####",
        '-' => ".....|.....|.....|.###.|.....|.....|.....",
        '\u{2014}' => ".....|.....|.....|#####|.....|.....|.....",
        '_' => ".....|.....|.....|.....|.....|.....|.....|#####",
        '.' => ".....|.....|.....|.....|.....|.##..|.##..",
        ',' => ".....|.....|.....|.....|.....|.##..|..#..|.#...",
        ':' => ".....|.##..|.##..|.....|.##..|.##..|.....",
        ';' => ".....|.##..|.##..|.....|.##..|.##..|..#..|.#...",
        '/' => "....#|....#|...#.|..#..|.#...|#....|#....",
        '\\' => "#....|#....|.#...|..#..|...#.|....#|....#",
        '(' => "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
        ')' => ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
        '[' => ".###.|.#...|.#...|.#...|.#...|.#...|.###.",
        ']' => ".###.|...#.|...#.|...#.|...#.|...#.|.###.",
        '+' => ".....|..#..|..#..|#####|..#..|..#..|.....",
        '=' => ".....|.....|#####|.....|#####|.....|.....",
        '<' => "...#.|..#..|.#...|#....|.#...|..#..|...#.",
        '>' => ".#...|..#..|...#.|....#|...#.|..#..|.#...",
        '\u{2264}' => "...##|.##..|#....|.##..|...##|.....|#####",
        '\u{2265}' => "##...|..##.|....#|..##.|##...|.....|#####",
        '%' => "##...|##..#|...#.|..#..|.#...|#..##|...##",
        '*' => ".....|..#..|#.#.#|.###.|#.#.#|..#..|.....",
        '#' => ".#.#.|.#.#.|#####|.#.#.|#####|.#.#.|.#.#.",
        '!' => "..#..|..#..|..#..|..#..|..#..|.....|..#..",
        '?' => ".###.|#...#|....#|...#.|..#..|.....|..#..",
        '|' => "..#..|..#..|..#..|..#..|..#..|..#..|..#..",
        '\'' => "..#..|..#..|.#...|.....|.....|.....|.....",
        '"' => ".#.#.|.#.#.|.....|.....|.....|.....|.....",
        '&' => ".##..|#..#.|#.#..|.#...|#.#.#|#..#.|.##.#",
        '@' => ".###.|#...#|#.###|#.#.#|#.###|#....|.####",
        '^' => "..#..|.#.#.|#...#|.....|.....|.....|.....",
        '~' => ".....|.....|.#...|#.#.#|...#.|.....|.....",
        '\u{00b7}' => ".....|.....|.....|..#..|.....|.....|.....",
        '\u{00d7}' => ".....|#...#|.#.#.|..#..|.#.#.|#...#|.....",
        '\u{03bc}' => ".....|.....|#...#|#...#|#...#|##.##|#.#.#|#....|#....",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scene: &str, rays: &str, accelerator: &str, median: f64, t_err_max: f64) -> Row {
        Row {
            scene: scene.to_string(),
            rays: rays.to_string(),
            accelerator: accelerator.to_string(),
            isa: "avx2".to_string(),
            threads: 8,
            pool_start: Some(crate::measure::PoolStart::Hot),
            ramp_up_ms: 5.0,
            count: 1 << 20,
            build_ms: 12.5,
            bytes: 1 << 20,
            mrays_median: median,
            mrays_min: median * 0.9,
            mrays_max: median * 1.1,
            kernel_mrays_median: None,
            camera_mrays_median: None,
            scaling: None,
            hitmiss_disagree: 0.0,
            wrong_triangle: 0.0,
            t_err_max,
            t_err_mean: t_err_max / 10.0,
        }
    }

    fn sample_rows() -> Vec<Row> {
        let mut rows = Vec::new();
        for (scene, rays, speed) in [
            ("sponza", "primary", 1.0),
            ("sponza", "bounce", 0.45),
            ("bunny", "primary", 1.6),
        ] {
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-sign-scalar-wt",
                31.0 * speed,
                0.0,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-left-scalar-wt",
                27.5 * speed,
                0.0,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-dist-scalar-wt",
                29.0 * speed,
                0.0,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-mid-left-scalar-wt",
                21.0 * speed,
                0.0,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-mid-sign-scalar-mt",
                22.0 * speed,
                3.2e-7,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-sign-scalar-mt",
                30.0 * speed,
                2.9e-7,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-rsign-scalar-mt",
                26.0 * speed,
                3.5e-7,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-dist-packet4-wt",
                52.0 * speed,
                0.0,
            ));
            rows.push(row(
                scene,
                rays,
                "bvh2-sah-sign-packet8-wt",
                74.0 * speed,
                1.1e-7,
            ));
            let mut grid = row(scene, rays, "grid-dda-wt", 18.0 * speed, 6e-8);
            grid.hitmiss_disagree = 2e-5;
            grid.wrong_triangle = 1e-5;
            rows.push(grid);
            let mut obvhs = row(scene, rays, "obvhs-cwbvh", 95.0 * speed, 2.4e-6);
            obvhs.wrong_triangle = 0.0012;
            rows.push(obvhs);
        }
        rows
    }

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("volley-plot-{}-{name}", std::process::id()))
    }

    #[test]
    fn svg_is_well_formed_with_one_circle_per_finite_row() {
        let mut rows = sample_rows();
        rows.push(row("sponza", "primary", "odd<&>\"'name", 5.0, 1e-3));
        let mut bad = row("sponza", "primary", "nan-speed", f64::NAN, 1e-3);
        bad.mrays_min = f64::NAN;
        rows.push(bad);
        rows.push(row("sponza", "primary", "inf-speed", f64::INFINITY, 1e-3));
        let s = svg(&rows);
        assert!(s.starts_with("<svg"));
        assert!(s.trim_end().ends_with("</svg>"));
        let finite = rows.iter().filter(|r| r.mrays_median.is_finite()).count();
        assert_eq!(s.matches("<circle").count(), finite);
        assert_eq!(s.matches("<circle").count(), s.matches("</circle>").count());
        assert_eq!(s.matches("<text").count(), s.matches("</text>").count());
        for r in rows.iter().filter(|r| r.mrays_median.is_finite()) {
            assert!(s.contains(&escape(&r.accelerator)), "{}", r.accelerator);
        }
        assert!(s.contains("odd&lt;&amp;&gt;&quot;&apos;name"));
        assert!(!s.contains("odd<"));
        assert!(s.contains("sponza \u{2014} primary (avx2, 8 threads)"));
        assert!(s.contains("Mrays/s (median, min\u{2013}max)"));
        assert!(s.contains("max relative t error"));
        assert!(s.contains("\u{2264}1e-12"));
        // Three panels, in order of first appearance.
        let a = s.find("sponza \u{2014} primary").unwrap();
        let b = s.find("sponza \u{2014} bounce").unwrap();
        let c = s.find("bunny \u{2014} primary").unwrap();
        assert!(a < b && b < c);
        // Shares are printed only when not zero.
        assert!(s.contains("obvhs-cwbvh (0.12%)"));
        assert!(s.contains("grid-dda-wt (0.0030%)"));
        assert!(!s.contains("bvh2-sah-sign-scalar-wt ("));
    }

    #[test]
    fn families_are_told_apart() {
        assert_eq!(Family::of("obvhs-cwbvh"), Family::Obvhs);
        assert_eq!(Family::of("grid-dda-wt"), Family::Grid);
        assert_eq!(Family::of("bvh2-sah-sign-packet8-wt"), Family::Packet);
        assert_eq!(Family::of("bvh2-sah-sign-scalar-wt"), Family::Scalar);
        let colors: Vec<Rgb> = Family::ALL.iter().map(|f| f.color()).collect();
        for (i, a) in colors.iter().enumerate() {
            assert!(colors[i + 1..].iter().all(|b| a != b));
        }
    }

    #[test]
    fn log_scale_is_monotone_and_clamped() {
        let (lo, hi, top, bottom) = (-12, -2, 40.0, 360.0);
        let mut prev = f64::INFINITY;
        let mut v = 1e-15;
        while v < 1.0 {
            let y = log_y(v, lo, hi, top, bottom);
            assert!(y <= prev, "not monotone at {v}");
            assert!((top..=bottom).contains(&y));
            prev = y;
            v *= 1.37;
        }
        // Larger errors are strictly higher up inside the axis range.
        assert!(log_y(1e-6, lo, hi, top, bottom) < log_y(1e-7, lo, hi, top, bottom));
        // At and below the floor: the bottom decade.
        let floor = log_y(1e-12, lo, hi, top, bottom);
        assert_eq!(log_y(0.0, lo, hi, top, bottom), floor);
        assert_eq!(log_y(-1.0, lo, hi, top, bottom), floor);
        assert_eq!(log_y(1e-300, lo, hi, top, bottom), floor);
        assert_eq!(floor, bottom - INNER_PAD);
        assert_eq!(log_y(1e-2, lo, hi, top, bottom), top + INNER_PAD);
        assert!(log_y(f64::NAN, lo, hi, top, bottom).is_finite());
        // Degenerate decade range.
        assert!(log_y(1e-5, -5, -5, top, bottom).is_finite());
    }

    #[test]
    fn decade_range_holds_the_data() {
        let rows = [
            row("s", "r", "a", 1.0, 0.0),
            row("s", "r", "b", 1.0, 3e-7),
            row("s", "r", "c", 1.0, 1e-3),
        ];
        let points: Vec<Point> = rows.iter().filter_map(Point::new).collect();
        assert_eq!(decades(&points), (-12, -3));
        let one = [row("s", "r", "a", 1.0, 1e-6)];
        let points: Vec<Point> = one.iter().filter_map(Point::new).collect();
        assert_eq!(decades(&points), (-6, -5));
        assert_eq!(decades(&[]), (FLOOR_DECADE, 0));
    }

    #[test]
    fn nice_axis_is_above_the_data() {
        for max in [
            0.3, 1.0, 7.3, 9.99, 10.0, 31.0, 99.0, 104.5, 1234.0, 1e-9, 3e300,
        ] {
            let (top, step) = nice_axis(max);
            assert!(top > max, "{max} -> {top}");
            assert!(top <= max * 2.5, "{max} -> {top}");
            let n = top / step;
            assert!((n - n.round()).abs() < 1e-6 && (1.0..=12.0).contains(&n));
        }
        assert_eq!(nice_axis(0.0), (1.0, 0.2));
        assert_eq!(nice_axis(f64::NAN), (1.0, 0.2));
        assert_eq!(tick_label(2.5, 2.5), "2.5");
        assert_eq!(tick_label(40.0, 20.0), "40");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
    }

    #[test]
    fn png_has_the_expected_size() {
        let rows = sample_rows();
        let path = temp("size.png");
        png(&rows, &path).unwrap();
        let img = image::open(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        // Three panels: two grid rows of two columns.
        assert_eq!(
            png_size(&rows),
            (2400, ((HEADER_H + 2.0 * PANEL_H) * 2.0) as u32)
        );
        assert_eq!((img.width(), img.height()), png_size(&rows));
        // Something other than the background was drawn.
        let rgb = img.to_rgb8();
        assert!(rgb.pixels().any(|p| p.0 == Family::Obvhs.color()));
        assert!(rgb.pixels().any(|p| p.0 == TEXT));
    }

    #[test]
    fn write_chooses_by_extension() {
        let rows = sample_rows();
        let svg_path = temp("ext.SVG");
        write(&rows, &svg_path).unwrap();
        let text = std::fs::read_to_string(&svg_path).unwrap();
        let _ = std::fs::remove_file(&svg_path);
        assert!(text.starts_with("<svg"));
        let png_path = temp("ext.Png");
        write(&rows, &png_path).unwrap();
        let bytes = std::fs::read(&png_path).unwrap();
        let _ = std::fs::remove_file(&png_path);
        assert_eq!(&bytes[..4], b"\x89PNG");

        let err = write(&rows, &temp("ext.jpg")).unwrap_err();
        assert!(err.contains(".jpg"), "{err}");
        let err = write(&rows, &temp("noext")).unwrap_err();
        assert!(err.contains("no extension"), "{err}");
        let dir = temp("missing-dir").join("plot.png");
        let err = png(&rows, &dir).unwrap_err();
        assert!(err.contains(&dir.display().to_string()), "{err}");
    }

    #[test]
    fn empty_rows_say_so() {
        let s = svg(&[]);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert!(s.contains("no rows"));
        assert!(!s.contains("<circle"));
        let path = temp("empty.png");
        png(&[], &path).unwrap();
        let img = image::open(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!((img.width(), img.height()), png_size(&[]));
    }

    #[test]
    fn nan_and_infinite_rows_do_not_panic() {
        let mut rows = Vec::new();
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -3.0, 1e308] {
            let mut r = row("s", "r", "weird", v, v);
            r.mrays_min = v;
            r.mrays_max = f64::NAN;
            r.hitmiss_disagree = v;
            r.wrong_triangle = v;
            r.t_err_mean = v;
            rows.push(r);
            let mut r = row("s", "only-nan-errors", "bvh2-sah-sign-scalar-wt", 10.0, v);
            r.hitmiss_disagree = f64::NAN;
            rows.push(r);
        }
        rows.push(row("t", "all-skipped", "x", f64::NAN, 0.0));
        let s = svg(&rows);
        let finite = rows.iter().filter(|r| r.mrays_median.is_finite()).count();
        assert_eq!(s.matches("<circle").count(), finite);
        assert!(!s.contains("NaN\""), "no NaN coordinates");
        assert!(s.contains("no finite throughput"));
        let path = temp("nan.png");
        png(&rows, &path).unwrap();
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn font_covers_the_fixed_texts() {
        let texts = [
            "Mrays/s (median, min\u{2013}max)",
            "max relative t error",
            "\u{2264}1e-12",
            "no rows",
            "no finite throughput",
            "scalar BVH packet BVH grid obvhs",
            "abcdefghijklmnopqrstuvwxyz ABCDEFGHIJKLMNOPQRSTUVWXYZ 0123456789",
            "-.,:/()+%_<>=[]",
        ];
        for t in texts {
            for c in t.chars() {
                assert!(glyph_pattern(c).is_some() || c == '\u{2013}', "{c:?}");
            }
        }
        for c in (' '..='~').filter(|c| glyph_pattern(*c).is_some()) {
            let p = glyph_pattern(c).unwrap();
            let lines: Vec<&str> = p.split('|').collect();
            assert!((7..=9).contains(&lines.len()), "{c:?}");
            assert!(lines.iter().all(|l| l.len() == 5), "{c:?}");
        }
    }

    /// Writes a sample figure to the temp dir for eyeballing:
    /// `cargo test --release --lib report::plot -- --ignored`.
    #[test]
    #[ignore]
    fn write_sample() {
        let rows = sample_rows();
        let dir = std::env::temp_dir();
        write(&rows, &dir.join("plot-sample.png")).unwrap();
        write(&rows, &dir.join("plot-sample.svg")).unwrap();
    }
}
