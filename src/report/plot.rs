//! The report's figures, drawn by `plotters` in the embedded DejaVu font
//! ([`crate::figure`]) as SVG or PNG, two panels to a row. From `dir/stem.ext`:
//!
//! 1. `dir/stem.ext`, a panel per `(scene, rays, threads)`: each row a circle
//!    at x = median Mrays/s (whisker min–max), y = the 99.9th percentile of
//!    the relative t error on a log axis (whisker mean–max; at most [`FLOOR`]
//!    and non-finite on the `≤1e-12` tick), labelled with the accelerator and
//!    the share of rays with a hit/miss disagreement or wrong triangle.
//! 2. `dir/stem-throughput.ext`, a panel per `(scene, rays)`: bars for the
//!    fastest one-thread volley (not obvhs or Embree), obvhs and Embree row.
//! 3. `dir/stem-scaling.ext`, only for accelerators run on several thread
//!    counts: median Mrays/s over threads, a panel per `(scene, rays)`.
//!
//! Colour tells the accelerator family, named in a strip on top. Rows with a
//! non-finite median are left out; no rows give "no rows" and figure 1 only.

use super::Row;
use crate::accel::{AccelSpec, Family};
use crate::figure::{FONT, register_font};
use plotters::coord::{Shift, types::RangedCoordf64};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Errors at or below this are drawn at this value, on the log axis's floor.
pub const FLOOR: f64 = 1e-12;
/// Size of one panel in pixels (SVG user units), and the top strip's height.
const PANEL: (u32, u32) = (720, 500);
const HEADER: u32 = 44;
/// Family names and Okabe–Ito colours (and Tol's wine for the kd-tree),
/// indexed by [`family`]: the
/// [`Family`] values in order, then rows whose names are not volley's
/// (another tracer's JSON).
const FAMILIES: [(&str, RGBColor); 10] = [
    (Family::ALL[0].label(), RGBColor(0, 114, 178)),
    (Family::ALL[1].label(), RGBColor(213, 94, 0)),
    (Family::ALL[2].label(), RGBColor(0, 0, 0)),
    (Family::ALL[3].label(), RGBColor(0, 158, 115)),
    (Family::ALL[4].label(), RGBColor(136, 34, 85)),
    (Family::ALL[5].label(), RGBColor(86, 180, 233)),
    (Family::ALL[6].label(), RGBColor(240, 228, 66)),
    (Family::ALL[7].label(), RGBColor(204, 121, 167)),
    (Family::ALL[8].label(), RGBColor(230, 159, 0)),
    ("other", RGBColor(120, 120, 120)),
];
/// The slot of each family in the best-row bars: volley, obvhs, Embree,
/// other.
const BAR_SLOTS: [usize; 9] = [0, 0, 0, 0, 0, 0, 1, 2, 3];
/// File-name suffixes and notes beside the legend, by figure.
const SUFFIXES: [&str; 3] = ["", "-throughput", "-scaling"];
const NOTES: [&str; 3] = [
    "label: accelerator (rays with a hit/miss disagreement or wrong triangle)",
    "one thread: the fastest volley, obvhs and Embree row",
    "median Mrays/s over thread count, one line per accelerator",
];

/// An accelerator's family, by its parsed name: an index into
/// [`FAMILIES`].
fn family(name: &str) -> usize {
    AccelSpec::parse_full(name).map_or(Family::ALL.len(), |s| {
        Family::ALL
            .iter()
            .position(|&f| f == s.family())
            .unwrap_or(0)
    })
}

fn color(r: &Row) -> RGBColor {
    FAMILIES[family(&r.accelerator)].1
}

fn font(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&RGBColor(34, 34, 34))
}

type Res<T = ()> = Result<T, String>;
type Area<DB> = DrawingArea<DB, Shift>;
/// A figure's panels: each a title and its rows.
type Panels<'a> = Vec<(String, Vec<&'a Row>)>;

/// Plotters' errors (and others) as this module's `String` errors.
fn msg<T, E: std::fmt::Display>(result: Result<T, E>) -> Res<T> {
    result.map_err(|e| e.to_string())
}

/// Writes the figures (see the module doc) and returns the paths written.
pub fn write(rows: &[Row], path: &Path) -> Res<Vec<PathBuf>> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext != "svg" && ext != "png" {
        let p = path.display();
        return Err(format!("{p}: cannot draw \"{ext}\"; use .svg or .png"));
    }
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let mut written = Vec::new();
    for (fig, panels) in figures(rows) {
        let out = path.with_file_name(format!("{stem}{}.{ext}", SUFFIXES[fig]));
        let fail = |e| format!("cannot write the figure {}: {e}", out.display());
        let bytes = render(fig, &panels, ext == "png").map_err(fail)?;
        std::fs::write(&out, bytes).map_err(|e| fail(e.to_string()))?;
        written.push(out);
    }
    Ok(written)
}

/// The error-against-throughput figure (figure 1) as SVG text.
pub fn svg(rows: &[Row]) -> Res<String> {
    let panels = figures(rows).swap_remove(0).1;
    msg(String::from_utf8(render(0, &panels, false)?))
}

/// Figure `fig` (0, 1 or 2) of `panels` as SVG or PNG bytes.
fn render(fig: usize, panels: &Panels, png: bool) -> Res<Vec<u8>> {
    register_font()?;
    let n = panels.len().max(1) as u32;
    let (w, h) = (PANEL.0 * n.min(2), HEADER + PANEL.1 * n.div_ceil(2));
    if !png {
        let mut svg = String::new();
        draw(SVGBackend::with_string(&mut svg, (w, h)), fig, panels)?;
        return Ok(svg.into_bytes());
    }
    let mut buf = vec![255; w as usize * h as usize * 3];
    draw(BitMapBackend::with_buffer(&mut buf, (w, h)), fig, panels)?;
    let img = image::RgbImage::from_raw(w, h, buf).ok_or("bad buffer")?;
    let mut png = std::io::Cursor::new(Vec::new());
    msg(img.write_to(&mut png, image::ImageFormat::Png))?;
    Ok(png.into_inner())
}

/// Rows with a finite median, grouped by `key` in order of first appearance.
fn groups<'a, K: PartialEq>(rows: &[&'a Row], key: fn(&Row) -> K) -> Vec<(K, Vec<&'a Row>)> {
    let mut out: Vec<(K, Vec<&Row>)> = Vec::new();
    for &r in rows.iter().filter(|r| r.mrays_median.is_finite()) {
        match out.iter_mut().find(|(k, _)| *k == key(r)) {
            Some((_, g)) => g.push(r),
            None => out.push((key(r), vec![r])),
        }
    }
    out
}

/// The figures to draw: figure 1 always, the others when they have panels.
fn figures(rows: &[Row]) -> Vec<(usize, Panels<'_>)> {
    let rows: Vec<&Row> = rows.iter().collect();
    let slot = |r: &Row| BAR_SLOTS[family(&r.accelerator)];
    let key = |r: &Row| (r.scene.clone(), r.rays.clone(), r.threads);
    let panels = groups(&rows, key).into_iter();
    let panels = panels.map(|((s, r, t), g)| (format!("{s} / {r} (threads: {t})"), g));
    let mut figs = vec![(0, panels.collect())];
    let (mut bars, mut scaling) = (Vec::new(), Vec::new());
    for ((scene, rays), g) in groups(&rows, |r| (r.scene.clone(), r.rays.clone())) {
        let name = format!("{scene} / {rays}");
        let mut one: Vec<&Row> = g.iter().copied().filter(|r| r.threads == 1).collect();
        one.sort_by(|a, b| b.mrays_median.total_cmp(&a.mrays_median));
        one.sort_by_key(|r| slot(r));
        let best = groups(&one, slot).into_iter().map(|(_, s)| s[0]);
        bars.push((name.clone(), best.collect()));
        let mut lines = groups(&g, |r| r.accelerator.clone());
        lines.retain(|(_, l)| l.iter().any(|r| r.threads != l[0].threads));
        scaling.push((name, lines.into_iter().flat_map(|l| l.1).collect()));
    }
    for (fig, mut panels) in [(1, bars), (2, scaling)] {
        panels.retain(|p: &(String, Vec<&Row>)| !p.1.is_empty());
        figs.extend((!panels.is_empty()).then_some((fig, panels)));
    }
    figs
}

fn draw<DB: DrawingBackend>(backend: DB, fig: usize, panels: &Panels) -> Res {
    let root = backend.into_drawing_area();
    msg(root.fill(&WHITE))?;
    let (head, body) = root.split_vertically(HEADER);
    let (n, all) = (panels.len(), panels.iter().flat_map(|p| &p.1));
    let fams = all.map(|r| family(&r.accelerator)).collect();
    legend(&head, fams, if n == 0 { "no rows" } else { NOTES[fig] })?;
    let cells = body.split_evenly((n.div_ceil(2).max(1), n.clamp(1, 2)));
    let panel = [error_panel, bar_panel, scaling_panel][fig];
    for (cell, (title, rows)) in cells.iter().zip(panels) {
        panel(cell, title, rows)?;
    }
    msg(root.present())
}

/// Colour swatches (squares, so that circles are only points) with the names
/// of the families present, then a note.
fn legend<DB: DrawingBackend>(area: &Area<DB>, fams: Vec<usize>, note: &str) -> Res {
    let (style, mut x) = (font(14), 16);
    let present = FAMILIES.iter().enumerate().filter(|f| fams.contains(&f.0));
    for (_, &(name, c)) in present {
        let swatch = Rectangle::new([(x, 16), (x + 12, 28)], c.filled());
        msg(area.draw(&swatch))?;
        msg(area.draw_text(name, &style, (x + 18, 15)))?;
        x += 36 + msg(area.estimate_text_size(name, &style))?.0 as i32;
    }
    let grey = font(13).color(&RGBColor(90, 90, 90));
    msg(area.draw_text(note, &grey, (x + 12, 16)))
}

/// A panel's chart with its mesh drawn: axis captions `desc`, y tick labels
/// `fmt`, and at most `n` ticks on each axis.
fn chart<'a, DB: DrawingBackend>(
    area: &'a Area<DB>,
    title: &str,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
    (desc, n): ([&str; 2], [usize; 2]),
    fmt: &dyn Fn(&f64) -> String,
) -> Res<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let mut b = ChartBuilder::on(area);
    b.caption(title, font(17)).margin(12).x_label_area_size(44);
    let mut chart = msg(b.y_label_area_size(72).build_cartesian_2d(x, y))?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(desc[0]).y_desc(desc[1]);
    mesh.x_labels(n[0]).y_labels(n[1]);
    mesh.x_label_formatter(&num).y_label_formatter(fmt);
    mesh.label_style(font(12)).axis_desc_style(font(13));
    msg(mesh.light_line_style(TRANSPARENT).draw())?;
    Ok(chart)
}

/// Tick labels of a linear axis.
fn num(v: &f64) -> String {
    format!("{}", (v * 1e6).round() / 1e6)
}

/// Figure 1's panel. The y axis is linear in `log10` of the error, ticked at
/// the decades. A label goes where, of the spots left and right of its point
/// and up to 20 lines above or below, it stays inside the plot and overlaps
/// the fewest markers and earlier labels, with a thin line to its point.
fn error_panel<DB: DrawingBackend>(area: &Area<DB>, title: &str, rows: &[&Row]) -> Res {
    let or = |v: f64, d: f64| if v.is_finite() { v } else { d };
    let log = |v: f64| or(v, 0.0).max(FLOOR).log10();
    let xmax = rows.iter().map(|r| or(r.mrays_max, r.mrays_median));
    let x = 0.0..xmax.fold(1e-9, f64::max) * 1.1;
    let three = |r: &&Row| [r.t_err_mean, r.t_err_p999, r.t_err_max];
    let errs = || rows.iter().flat_map(three).map(log);
    let lo = errs().fold(0.0, f64::min).floor();
    let hi = errs().fold(lo, f64::max).ceil().max(lo + 2.0);
    let x_desc = "Mrays/s (median, whisker min–max)";
    let y_desc = "relative t error (point: p99.9, bar: mean–max; ≤1e-12 at floor)";
    let tick = |v: &f64| format!("1e{v}").replace("1e-12", "≤1e-12");
    let ticks = [10, (hi - lo) as usize + 1];
    let ranges = (x, lo - 0.25..hi + 0.25);
    let mut chart = chart(area, title, ranges, ([x_desc, y_desc], ticks), &tick)?;
    let (style, mut spots, grey) = (font(11), Vec::new(), RGBColor(160, 160, 160));
    for r in rows {
        let (x, y, c) = (r.mrays_median, log(r.t_err_p999), color(r));
        let xs = vec![(or(r.mrays_min, x), y), (or(r.mrays_max, x), y)];
        let ys = vec![(x, log(r.t_err_mean)), (x, log(r.t_err_max))];
        msg(chart.draw_series([xs, ys].map(|w| PathElement::new(w, c))))?;
        msg(chart.draw_series([Circle::new((x, y), 4, c.filled())]))?;
        let label = match (r.hitmiss_disagree + r.wrong_triangle) * 100.0 {
            0.0 => r.accelerator.clone(),
            p @ 0.01.. => format!("{} ({p:.2}% wrong)", r.accelerator),
            p => format!("{} ({p:.1e}% wrong)", r.accelerator),
        };
        let (w, h) = msg(area.estimate_text_size(&label, &style))?;
        let pixel = chart.backend_coord(&(x, y));
        spots.push(((x, y), pixel, (w as i32, h as i32), label));
    }
    let (bx, by) = chart.plotting_area().get_pixel_range();
    let mark = |(_, (x, y), ..): &(_, (i32, i32), _, _)| [x - 5, y - 5, x + 5, y + 5];
    let mut taken: Vec<[i32; 4]> = spots.iter().map(mark).collect();
    let hit = |a: &[i32; 4], b: &[i32; 4]| a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
    let out = |r: [i32; 4]| r[0] < bx.start || r[2] > bx.end || r[1] < by.start || r[3] > by.end;
    for (at, (x, y), (w, h), label) in spots {
        let rect = |(dx, dy): (i32, i32)| [x + dx, y + dy, x + dx + w, y + dy + h];
        let overlaps = |r: [i32; 4]| taken.iter().filter(|t| hit(t, &r)).count();
        let cost = |o| overlaps(rect(o)) + 99 * out(rect(o)) as usize;
        let (l, m) = (-w - 7, -h / 2);
        let dys = (0..41).map(|i: i32| m + (i + 1) / 2 * h * (1 - 2 * (i % 2)));
        let spots = dys.flat_map(|dy| [(7, dy), (l, dy)]);
        let best = spots.min_by_key(|&o| cost(o)).unwrap_or((7, m));
        taken.push(rect(best));
        let ex = best.0 + if best.0 > 0 { 0 } else { w };
        let leader = PathElement::new(vec![(0, 0), (ex, best.1 + h / 2)], grey);
        let text = Text::new(label, best, &style);
        msg(chart.draw_series([EmptyElement::at(at) + leader + text]))?;
    }
    Ok(())
}

/// Figure 2's panel: volley's, obvhs's and Embree's bar in this order, each
/// named upwards from its foot in dark text, which reads on it and above it.
fn bar_panel<DB: DrawingBackend>(area: &Area<DB>, title: &str, rows: &[&Row]) -> Res {
    let top = rows.iter().map(|r| r.mrays_median).fold(1e-9, f64::max);
    let axes = (["", "Mrays/s (median)"], [0, 10]);
    let ranges = (-0.5..rows.len().max(2) as f64 - 0.5, 0.0..top * 1.1);
    let mut chart = chart(area, title, ranges, axes, &num)?;
    let style = font(13).transform(FontTransform::Rotate270);
    for (i, r) in rows.iter().enumerate() {
        let (x, v, c) = (i as f64, r.mrays_median, color(r));
        let shape = [(x - 0.3, 0.0), (x + 0.3, v)];
        let bar = Rectangle::new(shape, c.mix(0.4).filled());
        let edge = Rectangle::new(shape, c.stroke_width(2));
        msg(chart.draw_series([bar, edge]))?;
        let text = Text::new(format!("{v:.1}  {}", r.accelerator), (-7, -8), &style);
        msg(chart.draw_series([EmptyElement::at((x, 0.0)) + text]))?;
    }
    Ok(())
}

/// Figure 3's panel: a line's colour is its family's, paler for every second
/// and third line.
fn scaling_panel<DB: DrawingBackend>(area: &Area<DB>, title: &str, rows: &[&Row]) -> Res {
    let tmax = rows.iter().map(|r| r.threads).max().unwrap_or(1) as f64;
    let top = rows.iter().map(|r| r.mrays_median).fold(1e-9, f64::max);
    let desc = ["threads", "Mrays/s (median)"];
    let ranges = (0.5..tmax + 0.5, 0.0..top * 1.15);
    let axes = (desc, [(tmax as usize).min(10), 10]);
    let mut chart = chart(area, title, ranges, axes, &num)?;
    let lines = groups(rows, |r| r.accelerator.clone());
    for (k, (name, mut rs)) in lines.into_iter().enumerate() {
        rs.sort_by_key(|r| r.threads);
        let c = color(rs[0]).mix(1.0 - 0.3 * (k % 3) as f64).stroke_width(2);
        let ps = rs.iter().map(|r| (r.threads as f64, r.mrays_median));
        let key = move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c);
        let line = LineSeries::new(ps, c).point_size(3);
        msg(chart.draw_series(line))?.label(name).legend(key);
    }
    let mut key = chart.configure_series_labels();
    key.label_font(font(12)).background_style(WHITE.mix(0.85));
    msg(key.position(SeriesLabelPosition::UpperLeft).draw())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(accelerator: &str, threads: usize, median: f64, t_err: f64) -> Row {
        Row {
            scene: "bunny".into(),
            rays: "primary".into(),
            accelerator: accelerator.into(),
            isa: "avx2".into(),
            threads,
            pool_start: None,
            ramp_up_ms: 0.0,
            count: 1000,
            build_ms: 1.0,
            bytes: 1000,
            mrays_median: median,
            mrays_min: median * 0.9,
            mrays_max: median * 1.1,
            kernel_mrays_median: None,
            camera_mrays_median: None,
            scaling: None,
            hitmiss_disagree: 0.0,
            wrong_triangle: 0.0,
            t_err_max: t_err * 10.0,
            t_err_mean: t_err / 10.0,
            t_err_p999: t_err,
        }
    }

    /// Five families on bunny/primary (one row without error, one with a NaN
    /// median and a name that is not volley's), and obvhs on bunny/bounce.
    fn rows() -> Vec<Row> {
        let mut rows = vec![row("bvh2-sah-sign-scalar-wt", 1, 40.0, 0.0)];
        rows.push(row("bvh2-sah-sign-packet8-wt", 1, 30.0, 1e-7));
        rows.push(row("grid-exact-brick-nested-scalar-wt", 1, 20.0, 5e-8));
        rows.push(row("obvhs-bvh2-fast", 1, 95.0, 3e-6));
        rows.push(row("embree-high-16", 1, 120.0, 4e-7));
        rows.push(row("nan-median", 1, f64::NAN, 1e-7));
        rows.push(row("obvhs-cwbvh-slow", 1, 90.0, 2e-6));
        (rows[2].wrong_triangle, rows[6].rays) = (1e-5, "bounce".into());
        rows
    }

    #[test]
    fn svg_has_a_marker_and_a_label_per_finite_row_and_bad_paths_are_errors() {
        let rows = rows();
        let out = svg(&rows).unwrap();
        assert_eq!(out.matches("<circle").count(), rows.len() - 1, "{out}");
        for r in rows.iter().filter(|r| r.accelerator != "nan-median") {
            assert_eq!(out.matches(&r.accelerator).count(), 1, "{}", r.accelerator);
        }
        let texts = ["1.0e-3% wrong", "\n≤1e-12\n", "\n1e-6\n", "bounce (threads"];
        for text in texts
            .into_iter()
            .chain([0, 1, 3, 7, 8].map(|f| FAMILIES[f].0))
        {
            assert!(out.contains(text), "{text}");
        }
        assert!(!out.contains("nan-median") && svg(&[]).unwrap().contains("no rows"));
        let err = |p: &str| write(&rows, Path::new(p)).unwrap_err();
        assert!(err("f.txt").starts_with("f.txt: cannot draw \"txt\";"));
        assert_eq!(err("fig"), "fig: cannot draw \"\"; use .svg or .png");
        let e = err("/no/f.png");
        assert!(e.starts_with("cannot write the figure /no/f.png: "), "{e}");
        let names = [
            "grid-exact-brick-nested-cgt16-wt",
            "bvh2-mid-left-packet8-mt",
            "kd-sah-packet8-wt",
            "tinybvh",
        ];
        assert_eq!(names.map(family), [3, 1, 4, 9]);
    }

    #[test]
    fn png_and_sibling_figures_are_written() {
        let dir = std::env::temp_dir().join(format!("volley-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (fig, bars) = (dir.join("fig.png"), dir.join("fig-throughput.png"));
        assert_eq!(write(&rows(), &fig).unwrap(), [fig.clone(), bars.clone()]);
        for img in [&fig, &bars].map(|p| image::open(p).unwrap()) {
            assert_eq!((img.width(), img.height()), (2 * PANEL.0, HEADER + PANEL.1));
        }
        assert!(!dir.join("fig-scaling.png").exists());
        let mut rows = rows();
        rows.push(row("bvh2-sah-sign-packet8-wt", 4, 250.0, 1e-7));
        let written = write(&rows, &dir.join("fig.svg")).unwrap();
        assert_eq!(written.last(), Some(&dir.join("fig-scaling.svg")));
        let read = |name| std::fs::read_to_string(dir.join(name)).unwrap();
        let scaling = read("fig-scaling.svg");
        assert!(scaling.contains("sign-packet8-wt") && !scaling.contains("grid-exact"));
        let bars = read("fig-throughput.svg");
        for name in ["scalar-wt", "bvh2-fast", "120.0  embree-high-16", "cwbvh"] {
            assert_eq!(bars.matches(name).count(), 1, "{name}");
        }
        assert!(!bars.contains("grid-exact") && !bars.contains("packet8"));
        assert_eq!(write(&[], &fig).unwrap(), [fig]);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
