//! Cost images: each pixel coloured by the work the accelerator did for
//! that pixel's primary ray ([`crate::work`]), the picture BVH and grid
//! papers show beside their timings.
//!
//! The colour scale is linear from 0 (dark) to the scale's top (bright) on
//! the viridis map, stated in a legend strip below the image: what is
//! counted and on what basis, the accelerator and scene, the colour bar with
//! its ticks, and how many pixels lie above the top (drawn in the top
//! colour). The top is the caller's (`max`), so that images of several
//! accelerators share one scale, or else the 99.5th percentile of the
//! image's values rounded up to a round number (lane utilization: always 1).

use crate::figure::{FONT, register_font};
use crate::score::quantile;
use crate::work::RayWork;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// What a cost image shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CostKind {
    /// Traversal steps: node box tests (BVH) or cells visited (grids).
    Steps,
    /// Primitive tests.
    Prims,
    /// The lane share of each ray (packets only; [`crate::work`]): the
    /// SIMD utilization of the primitive tests its ray sat in.
    Lanes,
}

impl CostKind {
    /// The legend's words for a value, in `work`'s units.
    pub fn describe(self, work: &RayWork) -> String {
        match self {
            CostKind::Steps => format!("{} {}", work.steps_unit, work.basis.describe()),
            CostKind::Prims => format!("primitive tests {}", work.basis.describe()),
            CostKind::Lanes => {
                "share of its registers' primitive tests the ray's lane was active in".to_string()
            }
        }
    }

    /// The per-ray values of `work` this image shows, or why there are none.
    pub fn values(self, work: &RayWork) -> Result<&[f32], String> {
        match self {
            CostKind::Steps => Ok(&work.steps),
            CostKind::Prims => Ok(&work.prims),
            CostKind::Lanes => work.lanes.as_deref().ok_or_else(|| {
                "cost-lanes needs a packet accelerator (one ray per traversal has no lanes)"
                    .to_string()
            }),
        }
    }
}

/// The scale and totals of one cost image, as its legend and `--json`
/// state them.
#[derive(Clone, Debug, PartialEq)]
pub struct CostSummary {
    /// The value drawn in the top colour (and every value above it).
    pub scale_max: f64,
    pub sum: f64,
    pub mean: f64,
    pub max: f64,
    /// Pixels whose value is above `scale_max`.
    pub above_scale: usize,
    /// Pixels without a value (NaN: a lane share where the ray's register
    /// made no box test), drawn in [`NO_VALUE`] and left out of the sum.
    pub no_value: usize,
}

impl CostSummary {
    /// The summary of `values` on the scale `max`, or the default scale.
    pub fn of(values: &[f32], kind: CostKind, max: Option<f64>) -> Self {
        let sum: f64 = values
            .iter()
            .filter(|v| !v.is_nan())
            .map(|&v| v as f64)
            .sum();
        let no_value = values.iter().filter(|v| v.is_nan()).count();
        let largest = values.iter().fold(0.0f64, |m, &v| m.max(v as f64));
        let scale_max = match (kind, max) {
            (_, Some(m)) => m,
            (CostKind::Lanes, None) => 1.0,
            (_, None) => {
                let mut v: Vec<f64> = values
                    .iter()
                    .filter(|v| !v.is_nan())
                    .map(|&v| v as f64)
                    .collect();
                round_up(quantile(&mut v, 0.995))
            }
        };
        CostSummary {
            scale_max,
            sum,
            mean: sum / (values.len() - no_value).max(1) as f64,
            max: largest,
            above_scale: values.iter().filter(|&&v| v as f64 > scale_max).count(),
            no_value,
        }
    }
}

/// The smallest of 1, 2 or 5 times a power of ten at or above `v` (1 for
/// `v` ≤ 1).
pub fn round_up(v: f64) -> f64 {
    if !(v > 1.0) {
        return 1.0;
    }
    let p = 10f64.powf(v.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&x| x >= v * (1.0 - 1e-12))
        .unwrap_or(10.0 * p)
}

/// The colour of pixels without a value.
pub const NO_VALUE: [u8; 3] = [150, 150, 150];

/// The image's pixel colour for `value` on the scale `[0, max]`
/// ([`NO_VALUE`] for NaN).
pub fn color(value: f32, max: f64) -> [u8; 3] {
    if value.is_nan() {
        return NO_VALUE;
    }
    let h = if max > 0.0 {
        (value as f64 / max).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let c = ViridisRGB.get_color(h as f32);
    [c.0, c.1, c.2]
}

/// Height of the legend strip for an image `width` pixels wide.
pub fn legend_height(width: u32) -> u32 {
    if width >= 640 { 72 } else { 56 }
}

/// Writes the cost image of `values` (row-major, `width` × `height`) with
/// its legend below to the PNG file `path`. `title` names the accelerator
/// and scene; `what` says what is counted.
pub fn write_png(
    path: &Path,
    values: &[f32],
    (width, height): (u32, u32),
    summary: &CostSummary,
    what: &str,
    title: &str,
) -> Result<(), String> {
    if values.len() != width as usize * height as usize {
        return Err(format!(
            "internal error: {} cost values for a {width}x{height} image",
            values.len()
        ));
    }
    register_font()?;
    let strip = legend_height(width);
    let full = (width, height + strip);
    let mut buf = vec![255u8; full.0 as usize * full.1 as usize * 3];
    for (px, &v) in buf.chunks_exact_mut(3).zip(values) {
        px.copy_from_slice(&color(v, summary.scale_max));
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, full).into_drawing_area();
        let (_, legend) = root.split_vertically(height);
        draw_legend(&legend, width, summary, what, title).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    image::RgbImage::from_raw(full.0, full.1, buf)
        .ok_or("internal error: image buffer has the wrong size")?
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The legend strip: a title line, then the colour bar with five ticks.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    width: u32,
    s: &CostSummary,
    what: &str,
    title: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    area.fill(&WHITE)?;
    let small = width < 640;
    let size = if small { 11 } else { 14 };
    let text = (FONT, size).into_font().color(&BLACK);
    let above = if s.above_scale > 0 {
        format!(", {} pixels above the scale", s.above_scale)
    } else {
        String::new()
    };
    let grey = if s.no_value > 0 {
        format!(", grey: {} pixels without a value", s.no_value)
    } else {
        String::new()
    };
    let line = format!(
        "{what}: mean {:.2}, max {}{above}{grey}",
        s.mean,
        tick(s.max)
    );
    area.draw_text(&format!("{title}  ·  {line}"), &text, (8, 4))?;
    let (x0, x1) = (8i32, width as i32 - 8);
    let (y0, y1) = (size + 10, size + 24);
    let steps = (x1 - x0).max(1);
    for k in 0..steps {
        let v = s.scale_max * k as f64 / steps as f64;
        let [r, g, b] = color(v as f32, s.scale_max);
        area.draw(&Rectangle::new(
            [(x0 + k, y0), (x0 + k + 1, y1)],
            RGBColor(r, g, b).filled(),
        ))?;
    }
    for q in 0..=4 {
        let x = x0 + (steps * q) / 4;
        let label = tick(s.scale_max * q as f64 / 4.0);
        let label = if q == 4 && s.above_scale > 0 {
            format!("≥{label}")
        } else {
            label
        };
        area.draw(&PathElement::new([(x, y1), (x, y1 + 4)], BLACK))?;
        let pos = match q {
            0 => Pos::new(HPos::Left, VPos::Top),
            4 => Pos::new(HPos::Right, VPos::Top),
            _ => Pos::new(HPos::Center, VPos::Top),
        };
        area.draw_text(&label, &text.pos(pos), (x, y1 + 6))?;
    }
    Ok(())
}

/// A tick label: integers as such, fractions with two digits.
fn tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round())
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_scale_tops() {
        assert_eq!(round_up(0.3), 1.0);
        assert_eq!(round_up(1.0), 1.0);
        assert_eq!(round_up(1.5), 2.0);
        assert_eq!(round_up(37.0), 50.0);
        assert_eq!(round_up(50.0), 50.0);
        assert_eq!(round_up(51.0), 100.0);
        assert_eq!(round_up(120.0), 200.0);
    }

    #[test]
    fn the_scale_ends_in_the_brightest_colour_and_clamps() {
        assert_eq!(color(0.0, 10.0), color(-1.0, 10.0));
        assert_eq!(color(10.0, 10.0), color(1e9, 10.0));
        assert_ne!(color(0.0, 10.0), color(10.0, 10.0));
        // Viridis rises in brightness from dark violet to yellow.
        let sum = |c: [u8; 3]| c.iter().map(|&x| x as u32).sum::<u32>();
        assert!(sum(color(2.0, 10.0)) < sum(color(8.0, 10.0)));
    }

    #[test]
    fn summaries_count_the_pixels_above_the_scale() {
        let values: Vec<f32> = (0..1000).map(|i| i as f32 / 10.0).collect();
        let s = CostSummary::of(&values, CostKind::Steps, None);
        // p99.5 of 0.0..99.9 is 99.5, rounded up to 100: nothing above.
        assert_eq!((s.scale_max, s.above_scale), (100.0, 0));
        let s = CostSummary::of(&values, CostKind::Steps, Some(50.0));
        assert_eq!(s.above_scale, 499);
        assert!((s.mean - 49.95).abs() < 1e-9);
        assert_eq!(s.max, 99.9f32 as f64);
        let s = CostSummary::of(&[0.25, 0.5, f32::NAN], CostKind::Lanes, None);
        assert_eq!((s.scale_max, s.no_value, s.mean), (1.0, 1, 0.375));
        assert_eq!(color(f32::NAN, 1.0), NO_VALUE);
    }

    #[test]
    fn the_png_holds_the_image_and_its_legend() {
        let (w, h) = (64u32, 48u32);
        let values: Vec<f32> = (0..w * h).map(|i| (i % w) as f32).collect();
        let s = CostSummary::of(&values, CostKind::Steps, None);
        let path = std::env::temp_dir().join(format!("volley-cost-{}.png", std::process::id()));
        write_png(&path, &values, (w, h), &s, "box tests per ray", "test").unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        std::fs::remove_file(&path).ok();
        assert_eq!(img.dimensions(), (w, h + legend_height(w)));
        // The image part is the colour map, pixel for pixel.
        assert_eq!(img.get_pixel(0, 0).0, color(0.0, s.scale_max));
        assert_eq!(img.get_pixel(w - 1, h - 1).0, color(63.0, s.scale_max));
        // The legend has dark text on white.
        let legend_dark = (h..h + legend_height(w))
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 80))
            .count();
        assert!(legend_dark > 20, "{legend_dark} dark legend pixels");
        let err = write_png(&path, &values[1..], (w, h), &s, "", "").unwrap_err();
        assert!(err.contains("3071 cost values for a 64x48 image"), "{err}");
    }
}
