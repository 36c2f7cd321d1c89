//! `volley report --start-cost`: what a ray that begins inside the scene
//! pays before it can test its first primitive, the notes' open question
//! ("constant in a grid, log n in a hierarchy").
//!
//! Every object structure ([`ObjectStructure`]: the binary BVH, the wide
//! BVH, the uniform grid and the nested grid) is built over
//! - triangle soups of growing size in the unit cube ([`triangle_soup`]),
//!   rays starting at uniform points of the cube in uniform directions;
//! - and the scenes asked for, rays starting at their protocol bounce
//!   origins (on the surfaces, offset as the protocol offsets them), in the
//!   bounce directions.
//!
//! Each ray's segment is 10⁻⁶ of the scene's diagonal, so a structure does
//! only what locating the origin takes: the tree nodes whose boxes hold it,
//! the grid's entry and first cell, and the primitives of the leaves or
//! cells found there. Beside it, the same rays unbounded: the whole trace,
//! of which the start is a part. Work is counted per ray (nodes, grids,
//! cells, primitive tests); time is the median over the runs of
//! nanoseconds per ray, one thread, each structure's own single-ray call.

use crate::accel::ObjectStructure;
use crate::bvh::BuildParams;
use crate::figure::{FONT, register_font};
use crate::geometry::{Triangle, Watertight};
use crate::objects::ObjectAccel;
use crate::protocol;
use crate::ray::Ray;
use crate::report::SceneReference;
use crate::scene::{Pcg32, Scene, triangle_soup};
use glam::Vec3;
use plotters::prelude::*;
use serde_json::{Value, json};

/// The soups' sizes when none are given: three decades.
pub const DEFAULT_SIZES: [usize; 4] = [1_000, 10_000, 100_000, 1_000_000];
/// Rays per soup.
pub const SOUP_RAYS: usize = 100_000;
/// A start ray's segment, relative to the scene's diagonal.
pub const SEGMENT: f32 = 1e-6;

/// Where a case's rays start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origins {
    /// Uniform points of a soup's cube.
    Uniform,
    /// A scene's protocol bounce origins.
    Bounce,
}

impl Origins {
    pub fn name(self) -> &'static str {
        match self {
            Origins::Uniform => "uniform",
            Origins::Bounce => "bounce",
        }
    }
}

/// One structure on one case.
#[derive(Clone, Debug, PartialEq)]
pub struct StartRow {
    /// `soup` or the scene's name.
    pub case: String,
    pub origins: Origins,
    pub triangles: usize,
    pub structure: ObjectStructure,
    pub rays: usize,
    /// Median nanoseconds per ray of the start rays, and of the same rays
    /// unbounded.
    pub start_ns: f64,
    pub full_ns: f64,
    /// Per start ray: nodes, grids, cells and primitive tests.
    pub start_work: [f64; 4],
    /// Per unbounded ray, the same.
    pub full_work: [f64; 4],
}

/// What [`run`] reports as it goes.
pub enum Progress<'a> {
    Case { case: &'a str, triangles: usize },
    Row(&'a StartRow),
}

/// Rays from uniform points of the unit cube in uniform directions, each
/// `SEGMENT` long (the soups' diagonal is about √3; the segment is what
/// matters, not its exact length).
pub fn uniform_start_rays(count: usize) -> Vec<Ray> {
    let mut dirs = Pcg32::new(0x57a27, 3);
    let mut origins = Pcg32::new(0x57a27, 4);
    (0..count)
        .map(|_| {
            let d = loop {
                let d = Vec3::new(
                    dirs.range_f32(-1.0, 1.0),
                    dirs.range_f32(-1.0, 1.0),
                    dirs.range_f32(-1.0, 1.0),
                );
                if (0.01..=1.0).contains(&d.length_squared()) {
                    break d.normalize();
                }
            };
            let o = Vec3::new(origins.next_f32(), origins.next_f32(), origins.next_f32());
            Ray::new(o, d, 0.0, SEGMENT)
        })
        .collect()
}

/// The protocol's bounce rays of `scene`, at most [`SOUP_RAYS`] of them
/// (evenly strided), each cut to `SEGMENT` of the scene's diagonal past its
/// `tmin`.
pub fn bounce_start_rays(scene: &Scene) -> Vec<Ray> {
    let reference = SceneReference::new(scene);
    let primary = protocol::primary_rays(scene);
    let hits = reference.hits(&primary);
    let diagonal = scene.bounds().diagonal();
    let bounce = protocol::bounce_rays(scene, &primary, &hits);
    let stride = bounce.len().div_ceil(SOUP_RAYS).max(1);
    bounce
        .into_iter()
        .step_by(stride)
        .map(|r| {
            let length = SEGMENT * diagonal / r.dir.length();
            Ray::new(r.origin, r.dir, r.tmin, r.tmin + length)
        })
        .collect()
}

/// Every structure over `tris` on `rays` (start rays; the unbounded ones
/// are made from them).
fn case_rows(
    case: &str,
    origins: Origins,
    tris: &[Triangle],
    rays: &[Ray],
    runs: usize,
    progress: &mut impl FnMut(Progress),
) -> Result<Vec<StartRow>, String> {
    progress(Progress::Case {
        case,
        triangles: tris.len(),
    });
    let unbounded: Vec<Ray> = rays
        .iter()
        .map(|r| Ray::new(r.origin, r.dir, r.tmin, f32::INFINITY))
        .collect();
    let mut rows = Vec::new();
    for &structure in ObjectStructure::ALL {
        let a = ObjectAccel::<Watertight>::build(structure, tris, BuildParams::default())
            .map_err(|e| format!("{case}: {structure}: {e}"))?;
        let (start_ns, start_work) = a.time_and_work(rays, runs);
        let (full_ns, full_work) = a.time_and_work(&unbounded, runs);
        let row = StartRow {
            case: case.to_string(),
            origins,
            triangles: tris.len(),
            structure,
            rays: rays.len(),
            start_ns,
            full_ns,
            start_work,
            full_work,
        };
        progress(Progress::Row(&row));
        rows.push(row);
    }
    Ok(rows)
}

/// The triangles of a scene [`run`] can measure: a flat triangle scene.
pub fn check_scene(scene: &Scene) -> Result<&[Triangle], String> {
    if scene.is_instanced() {
        return Err(format!(
            "{}: an instanced scene has no one structure to start in; give a flat scene",
            scene.name
        ));
    }
    scene.triangles().ok_or_else(|| {
        format!(
            "{}: start costs need a triangle scene (bounce origins and the grids are triangles')",
            scene.name
        )
    })
}

/// The start cost of every structure on soups of `sizes` triangles and at
/// the bounce origins of `scenes` (triangle scenes; others are refused by
/// name).
pub fn run(
    sizes: &[usize],
    scenes: &[Scene],
    runs: usize,
    mut progress: impl FnMut(Progress),
) -> Result<Vec<StartRow>, String> {
    for scene in scenes {
        check_scene(scene)?;
    }
    let mut rows = Vec::new();
    let uniform = uniform_start_rays(SOUP_RAYS);
    for &n in sizes {
        let tris = triangle_soup(n, 0x5eed);
        rows.extend(case_rows(
            "soup",
            Origins::Uniform,
            &tris,
            &uniform,
            runs,
            &mut progress,
        )?);
    }
    for scene in scenes {
        let tris = check_scene(scene)?;
        let rays = bounce_start_rays(scene);
        rows.extend(case_rows(
            &scene.name,
            Origins::Bounce,
            tris,
            &rays,
            runs,
            &mut progress,
        )?);
    }
    Ok(rows)
}

/// The rows as a table, one line each.
pub fn table(rows: &[StartRow]) -> String {
    let mut out = format!(
        "{:<12} {:>9} {:<8} {:>9} {:>8} {:>7} {:>7} {:>7} {:>9} {:>7}\n",
        "case",
        "triangles",
        "struct",
        "start ns",
        "nodes",
        "grids",
        "cells",
        "prims",
        "full ns",
        "start %"
    );
    for r in rows {
        let [nodes, grids, cells, prims] = r.start_work;
        out += &format!(
            "{:<12} {:>9} {:<8} {:>9.1} {:>8.2} {:>7.2} {:>7.2} {:>7.2} {:>9.1} {:>6.1}%\n",
            r.case,
            r.triangles,
            r.structure.name(),
            r.start_ns,
            nodes,
            grids,
            cells,
            prims,
            r.full_ns,
            100.0 * r.start_ns / r.full_ns
        );
    }
    out
}

/// The rows as JSON: one object per row.
pub fn to_json(rows: &[StartRow]) -> String {
    let work = |w: [f64; 4]| json!({"nodes": w[0], "grids": w[1], "cells": w[2], "prims": w[3]});
    let v: Vec<Value> = rows
        .iter()
        .map(|r| {
            json!({
                "case": r.case,
                "origins": r.origins.name(),
                "triangles": r.triangles,
                "structure": r.structure.name(),
                "rays": r.rays,
                "start_ns": r.start_ns,
                "full_ns": r.full_ns,
                "start_work": work(r.start_work),
                "full_work": work(r.full_work),
                "isa": crate::isa(),
                "threads": 1,
            })
        })
        .collect();
    serde_json::to_string_pretty(&v).expect("rows serialize")
}

/// Colours of the structures (Okabe–Ito, and Tol's wine for the kd-tree),
/// in [`ObjectStructure::ALL`] order.
const COLOURS: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(230, 159, 0),
    RGBColor(136, 34, 85),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
];

/// Draws the start cost against triangles, log–log, to an `.svg` or
/// `.png` file: on the left nanoseconds per start ray, on the right its
/// steps (tree nodes, or grid entries plus cells). Soups are lines, one per
/// structure; scenes' bounce origins are hollow marks in the same colour.
pub fn write_plot(rows: &[StartRow], path: &std::path::Path) -> Result<(), String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let fail = |e: String| format!("cannot write the figure {}: {e}", path.display());
    let bytes = match ext {
        "svg" => {
            let mut svg = String::new();
            draw(SVGBackend::with_string(&mut svg, (1280, 560)), rows).map_err(fail)?;
            svg.into_bytes()
        }
        "png" => {
            let (w, h) = (1280u32, 560u32);
            let mut buf = vec![255; w as usize * h as usize * 3];
            draw(BitMapBackend::with_buffer(&mut buf, (w, h)), rows).map_err(fail)?;
            let img = image::RgbImage::from_raw(w, h, buf).ok_or(fail("bad buffer".into()))?;
            let mut png = std::io::Cursor::new(Vec::new());
            img.write_to(&mut png, image::ImageFormat::Png)
                .map_err(|e| fail(e.to_string()))?;
            png.into_inner()
        }
        _ => {
            return Err(format!(
                "{}: cannot draw \"{ext}\"; use .svg or .png",
                path.display()
            ));
        }
    };
    std::fs::write(path, bytes).map_err(|e| fail(e.to_string()))
}

/// What a panel plots of a row.
type Metric = fn(&StartRow) -> f64;

/// A start row's steps: tree nodes, or grid entries and cells.
fn steps(r: &StartRow) -> f64 {
    r.start_work[0] + r.start_work[1] + r.start_work[2]
}

fn draw<B: DrawingBackend>(backend: B, rows: &[StartRow]) -> Result<(), String> {
    register_font()?;
    let msg = |e: &dyn std::fmt::Display| e.to_string();
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(|e| msg(&e))?;
    let height = root.dim_in_pixel().1 as i32;
    root.draw(&Text::new(
        "lines: soups, uniform origins; hollow rings: a scene's protocol bounce origins, at its triangle count",
        (16, height - 18),
        (FONT, 13),
    ))
    .map_err(|e| msg(&e))?;
    let title = format!(
        "start cost of rays that begin inside the scene (segment 1e-6 of the diagonal), one thread, {}",
        crate::isa()
    );
    let root = root.titled(&title, (FONT, 18)).map_err(|e| msg(&e))?;
    let panels = root.split_evenly((1, 2));
    let metrics: [(&str, Metric); 2] = [
        ("ns per start ray", |r| r.start_ns),
        ("steps per start ray (nodes; grid entries + cells)", steps),
    ];
    let positive = |v: f64| v.is_finite() && v > 0.0;
    for (panel, (label, value)) in panels.iter().zip(metrics) {
        let xs: Vec<f64> = rows.iter().map(|r| r.triangles as f64).collect();
        let ys: Vec<f64> = rows.iter().map(value).filter(|&v| positive(v)).collect();
        let range = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(0.0, f64::max);
            if lo.is_finite() && hi > 0.0 {
                (lo / 1.5)..(hi * 1.5)
            } else {
                1.0..10.0
            }
        };
        let mut chart = ChartBuilder::on(panel)
            .margin(16)
            .margin_bottom(28)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(range(&xs).log_scale(), range(&ys).log_scale())
            .map_err(|e| msg(&e))?;
        chart
            .configure_mesh()
            .x_desc("triangles")
            .y_desc(label)
            .x_label_formatter(&|x| format!("{x:.0e}"))
            .y_label_formatter(&|y| format!("{y}"))
            .label_style((FONT, 13))
            .draw()
            .map_err(|e| msg(&e))?;
        for (k, &structure) in ObjectStructure::ALL.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let points = |origins: Origins| -> Vec<(f64, f64)> {
                rows.iter()
                    .filter(|r| r.structure == structure && r.origins == origins)
                    .map(|r| (r.triangles as f64, value(r)))
                    .filter(|&(_, y)| positive(y))
                    .collect()
            };
            let soup = points(Origins::Uniform);
            chart
                .draw_series(LineSeries::new(soup.clone(), colour.stroke_width(2)))
                .map_err(|e| msg(&e))?
                .label(structure.name())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(soup.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(|e| msg(&e))?;
            let bounce = points(Origins::Bounce);
            chart
                .draw_series(
                    bounce
                        .iter()
                        .map(|&p| Circle::new(p, 6, colour.stroke_width(2))),
                )
                .map_err(|e| msg(&e))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| msg(&e))?;
    }
    root.present().map_err(|e| msg(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::load_scene;

    #[test]
    fn start_rays_are_short_segments_from_inside_the_scene() {
        let rays = uniform_start_rays(2000);
        assert!(rays.iter().all(|r| {
            let inside = r.origin.cmpge(Vec3::ZERO).all() && r.origin.cmplt(Vec3::ONE).all();
            inside && r.tmin == 0.0 && r.tmax == SEGMENT && (r.dir.length() - 1.0).abs() < 1e-6
        }));
        let scene = load_scene("stadium-1e2").unwrap();
        let bounce = bounce_start_rays(&scene);
        let diagonal = scene.bounds().diagonal();
        assert!(!bounce.is_empty());
        for r in &bounce {
            let length = (r.tmax - r.tmin) * r.dir.length();
            assert!((length / (SEGMENT * diagonal) - 1.0).abs() < 1e-3, "{r:?}");
        }
    }

    /// The notes' claim, in counted work: a grid starts in one entry and
    /// one cell at every size (give or take the few rays whose origin lies
    /// outside the soup's box, or within a segment of a cell wall), while
    /// the trees' start grows.
    #[test]
    fn grids_start_in_one_cell_and_trees_deeper_as_the_soup_grows() {
        let rows = run(&[1_000, 20_000], &[], 1, |_| {}).unwrap();
        assert_eq!(rows.len(), 2 * ObjectStructure::ALL.len());
        let row = |n: usize, s: ObjectStructure| {
            rows.iter()
                .find(|r| r.triangles == n && r.structure == s)
                .unwrap()
        };
        for n in [1_000, 20_000] {
            let grid = row(n, ObjectStructure::Grid).start_work;
            assert!((0.99..=1.0).contains(&grid[1]), "grid entries {grid:?}");
            assert!((0.99..=1.01).contains(&grid[2]), "cells {grid:?}");
        }
        for s in [
            ObjectStructure::Bvh2,
            ObjectStructure::Wide,
            ObjectStructure::Kd,
        ] {
            let (small, large) = (row(1_000, s).start_work[0], row(20_000, s).start_work[0]);
            assert!(large > small + 1.0, "{s}: {small} then {large} nodes");
            // The full trace does more than its start.
            assert!(row(20_000, s).full_work[0] > large, "{s}");
        }
        let json: Value = serde_json::from_str(&to_json(&rows)).unwrap();
        assert_eq!(json.as_array().unwrap().len(), rows.len());
        assert_eq!(json[0]["structure"], ObjectStructure::ALL[0].name());
        assert_eq!(table(&rows).lines().count(), rows.len() + 1);
    }

    #[test]
    fn sphere_and_instanced_scenes_are_refused_by_name() {
        let spheres = load_scene("flake-spheres").unwrap();
        let err = run(&[], &[spheres], 1, |_| {}).unwrap_err();
        assert!(
            err.starts_with("flake-spheres: start costs need a triangle scene"),
            "{err}"
        );
        let knots = load_scene("knots-1e4").unwrap();
        let err = run(&[], &[knots], 1, |_| {}).unwrap_err();
        assert!(err.contains("knots-1e4: an instanced scene"), "{err}");
    }
}
