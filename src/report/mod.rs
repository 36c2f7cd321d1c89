//! The report: every accelerator on every chosen scene and ray set, one row
//! each with throughput beside the error against the f64 reference, so error
//! can be read against run time (PROTOCOL.md, "Scores" and "Report rows").

pub mod plot;
pub mod run;
pub mod start;
pub mod stress;

use crate::accel::{AccelSpec, Accelerator};
use crate::measure::{self, Measurement, PoolStart, Throughput};
use crate::protocol::{self, RaySet};
use crate::ray::Ray;
use crate::reference::{RefHit, Reference};
use crate::scene::{Geometry, Scene};
use serde_json::{Value, json};
use std::time::Duration;

/// One report row: one accelerator on one scene and ray set.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub scene: String,
    /// `"primary"`, `"bounce"` or a ray file's name.
    pub rays: String,
    pub accelerator: String,
    pub isa: String,
    pub threads: usize,
    /// How a row on more than one thread started its clock (`None` for one
    /// thread).
    pub pool_start: Option<PoolStart>,
    /// Milliseconds each tracing thread spun before the clock started
    /// ([`measure::RAMP_UP`]; 0 for none).
    pub ramp_up_ms: f64,
    pub count: usize,
    pub build_ms: f64,
    pub bytes: usize,
    /// The user's call (rays in their layout, hits in ray order; see
    /// [`measure`]): median, min and max Mrays/s.
    pub mrays_median: f64,
    pub mrays_min: f64,
    pub mrays_max: f64,
    /// The kernel alone (prepared SoA rays, SoA hit columns), median Mrays/s;
    /// `None` where it is the same work as the user's call.
    pub kernel_mrays_median: Option<f64>,
    /// The camera's primary rays made in registers, never stored
    /// ([`Accelerator::trace_camera`]), median Mrays/s; `None` for other
    /// ray sets and accelerators without a kernel of their own.
    pub camera_mrays_median: Option<f64>,
    /// Throughput over that of the same accelerator on one thread, measured
    /// side by side: the median of the per-round ratios
    /// ([`measure::Throughput::median_ratio_to`]). `None` for one thread or
    /// without a one-thread row.
    pub scaling: Option<f64>,
    pub hitmiss_disagree: f64,
    pub wrong_triangle: f64,
    pub t_err_max: f64,
    pub t_err_mean: f64,
    /// The 99.9th percentile of the relative t error
    /// ([`crate::score::ErrorStats::t_err_p999`]).
    pub t_err_p999: f64,
}

impl Row {
    pub fn new(
        scene: &str,
        rays: &str,
        accel: &dyn Accelerator,
        threads: usize,
        m: &Measurement,
    ) -> Self {
        Row {
            scene: scene.to_string(),
            rays: rays.to_string(),
            accelerator: accel.name().to_string(),
            isa: crate::isa().to_string(),
            threads,
            pool_start: (threads > 1).then_some(PoolStart::Hot),
            ramp_up_ms: measure::RAMP_UP.as_secs_f64() * 1e3,
            count: m.hits.len(),
            build_ms: accel.build_ms(),
            bytes: accel.bytes(),
            mrays_median: m.throughput.median(),
            mrays_min: m.throughput.min(),
            mrays_max: m.throughput.max(),
            kernel_mrays_median: m.kernel.as_ref().map(Throughput::median),
            camera_mrays_median: m.camera.as_ref().map(Throughput::median),
            scaling: None,
            hitmiss_disagree: m.errors.hitmiss_share(),
            wrong_triangle: m.errors.wrong_triangle_share(),
            t_err_max: m.errors.t_err_max,
            t_err_mean: m.errors.t_err_mean(),
            t_err_p999: m.errors.t_err_p999,
        }
    }

    /// The row as its clock started: `pool_start` (kept only for rows on
    /// several threads) after `ramp_up` (none when the pool starts cold; see
    /// [`measure::Contender`]).
    pub fn with_start(mut self, pool_start: PoolStart, ramp_up: Duration) -> Self {
        if self.threads > 1 {
            self.pool_start = Some(pool_start);
        }
        self.ramp_up_ms = match pool_start {
            PoolStart::Hot => ramp_up.as_secs_f64() * 1e3,
            PoolStart::Cold => 0.0,
        };
        self
    }

    /// The row with its `scaling` over one thread.
    pub fn with_scaling(mut self, scaling: Option<f64>) -> Self {
        self.scaling = scaling;
        self
    }

    /// The row as PROTOCOL.md's JSON object (non-finite numbers as null),
    /// with `pool_start` (`"hot"`, `"cold"`, or null for one thread),
    /// `ramp_up_ms` and `scaling` (null for none) added.
    pub fn to_json(&self) -> Value {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        json!({
            "scene": self.scene, "rays": self.rays, "accelerator": self.accelerator,
            "isa": self.isa, "threads": self.threads,
            "pool_start": self.pool_start.map(PoolStart::name),
            "ramp_up_ms": num(self.ramp_up_ms), "count": self.count,
            "build_ms": num(self.build_ms), "bytes": self.bytes,
            "mrays_median": num(self.mrays_median), "mrays_min": num(self.mrays_min),
            "mrays_max": num(self.mrays_max),
            "kernel_mrays_median": self.kernel_mrays_median.map(num),
            "camera_mrays_median": self.camera_mrays_median.map(num),
            "scaling": self.scaling.map(num),
            "hitmiss_disagree": num(self.hitmiss_disagree),
            "wrong_triangle": num(self.wrong_triangle),
            "t_err_max": num(self.t_err_max), "t_err_mean": num(self.t_err_mean),
            "t_err_p999": num(self.t_err_p999),
        })
    }

    /// Reads a row back from its JSON object (for `--accel auto`).
    pub fn from_json(v: &Value) -> Option<Row> {
        let s = |k: &str| v.get(k)?.as_str().map(str::to_string);
        let f = |k: &str| v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
        let u = |k: &str| v.get(k).and_then(Value::as_u64).unwrap_or(0) as usize;
        Some(Row {
            scene: s("scene")?,
            rays: s("rays")?,
            accelerator: s("accelerator")?,
            isa: s("isa")?,
            threads: u("threads"),
            pool_start: match v.get("pool_start").and_then(Value::as_str) {
                Some("cold") => Some(PoolStart::Cold),
                Some(_) => Some(PoolStart::Hot),
                None => None,
            },
            ramp_up_ms: v.get("ramp_up_ms").and_then(Value::as_f64).unwrap_or(0.0),
            count: u("count"),
            build_ms: f("build_ms"),
            bytes: u("bytes"),
            mrays_median: f("mrays_median"),
            mrays_min: f("mrays_min"),
            mrays_max: f("mrays_max"),
            kernel_mrays_median: v.get("kernel_mrays_median").and_then(Value::as_f64),
            camera_mrays_median: v.get("camera_mrays_median").and_then(Value::as_f64),
            scaling: v.get("scaling").and_then(Value::as_f64),
            hitmiss_disagree: f("hitmiss_disagree"),
            wrong_triangle: f("wrong_triangle"),
            t_err_max: f("t_err_max"),
            t_err_mean: f("t_err_mean"),
            t_err_p999: f("t_err_p999"),
        })
    }
}

/// All rows as a JSON array.
pub fn to_json(rows: &[Row]) -> String {
    let v: Vec<Value> = rows.iter().map(Row::to_json).collect();
    serde_json::to_string_pretty(&v).expect("rows serialize")
}

/// Whether `name` is a comparison row (obvhs or Embree), not one of
/// volley's own accelerators.
pub fn is_comparison(name: &str) -> bool {
    AccelSpec::parse_full(name).is_some_and(|s| s.family().is_comparison())
}

/// The f64 reference of a scene, whatever its primitive kind.
pub enum SceneReference {
    Triangles(Reference<crate::geometry::Triangle>),
    Spheres(Reference<crate::geometry::Sphere>),
    /// An instanced scene's meshes under its instances.
    Instanced(crate::reference::InstancedReference),
}

impl SceneReference {
    pub fn new(scene: &Scene) -> Self {
        if let (true, Some(tris)) = (scene.is_instanced(), scene.triangles()) {
            return SceneReference::Instanced(crate::reference::InstancedReference::new(
                tris,
                &scene.object_spans(),
                &scene.instances,
            ));
        }
        match &scene.geometry {
            Geometry::Triangles(t) => SceneReference::Triangles(Reference::new(t)),
            Geometry::Spheres(s) => SceneReference::Spheres(Reference::new(s)),
        }
    }

    /// Reference hits, in parallel over the current rayon pool.
    pub fn hits(&self, rays: &[Ray]) -> Vec<Option<RefHit>> {
        match self {
            SceneReference::Triangles(r) => measure::reference_hits(r, rays),
            SceneReference::Spheres(r) => measure::reference_hits(r, rays),
            SceneReference::Instanced(r) => {
                use rayon::prelude::*;
                rays.par_iter().map(|ray| r.closest_hit(ray)).collect()
            }
        }
    }
}

/// A ray set ready to measure: its rays and their reference hits.
pub struct PreparedRays {
    pub name: String,
    pub rays: Vec<Ray>,
    pub reference: Vec<Option<RefHit>>,
    /// `Some(width)` when the rays are a row-major image (primary rays).
    pub image_width: Option<usize>,
    /// The camera that made them, for the protocol's primary rays.
    pub camera: Option<crate::scene::CameraBasis>,
}

/// The protocol's ray sets of a scene with their reference hits. Bounce
/// rays need triangles; a sphere scene gets primary rays only. Refracted
/// rays ([`RaySet::Refract`]) come only from scenes with dielectrics.
pub fn protocol_rays(
    scene: &Scene,
    reference: &SceneReference,
    sets: &[RaySet],
) -> Vec<PreparedRays> {
    let primary = protocol::primary_rays(scene);
    let primary_ref = reference.hits(&primary);
    let mut out = Vec::new();
    if sets.contains(&RaySet::Bounce) && scene.triangles().is_some() {
        let bounce = protocol::bounce_rays(scene, &primary, &primary_ref);
        let bounce_ref = reference.hits(&bounce);
        out.push(PreparedRays {
            name: RaySet::Bounce.name().into(),
            rays: bounce,
            reference: bounce_ref,
            image_width: None,
            camera: None,
        });
    }
    if sets.contains(&RaySet::Refract) {
        let refract = protocol::refracted_rays(scene, &primary, &primary_ref);
        if !refract.is_empty() {
            let refract_ref = reference.hits(&refract);
            out.push(PreparedRays {
                name: RaySet::Refract.name().into(),
                rays: refract,
                reference: refract_ref,
                image_width: None,
                camera: None,
            });
        }
    }
    if sets.contains(&RaySet::Primary) {
        out.insert(
            0,
            PreparedRays {
                name: RaySet::Primary.name().into(),
                rays: primary,
                reference: primary_ref,
                image_width: Some(protocol::WIDTH as usize),
                camera: Some(scene.camera.basis(protocol::WIDTH, protocol::HEIGHT)),
            },
        );
    }
    out
}

fn human_bytes(b: usize) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{b} B")
    }
}

fn sci(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.is_finite() {
        format!("{x:.1e}")
    } else {
        "-".into()
    }
}

fn pct(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{:.4}%", x * 100.0)
    }
}

/// One text table per scene and ray set, rows in the given order.
pub fn table(rows: &[Row]) -> String {
    let mut out = String::new();
    let mut groups: Vec<(String, String)> = Vec::new();
    for r in rows {
        let key = (r.scene.clone(), r.rays.clone());
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    for (scene, rays) in groups {
        let group: Vec<&Row> = rows
            .iter()
            .filter(|r| r.scene == scene && r.rays == rays)
            .collect();
        let count = group.first().map_or(0, |r| r.count);
        out.push_str(&format!("\n{scene} / {rays}: {count} rays\n"));
        let w = group
            .iter()
            .map(|r| r.accelerator.len())
            .max()
            .unwrap_or(10)
            .max(11);
        out.push_str(&format!(
            "{:<w$} {:>6} {:>3} {:>9} {:>9} {:>8} {:>15} {:>7} {:>7} {:>6} {:>9} {:>9} {:>8} {:>8} {:>8}\n",
            "accelerator",
            "isa",
            "thr",
            "build ms",
            "bytes",
            "Mrays/s",
            "(min-max)",
            "kernel",
            "camera",
            "vs 1t",
            "hit/miss",
            "wrong tri",
            "t err max",
            "p99.9",
            "mean"
        ));
        for r in group {
            out.push_str(&format!(
                "{:<w$} {:>6} {:>3} {:>9.1} {:>9} {:>8.2} {:>15} {:>7} {:>7} {:>6} {:>9} {:>9} {:>8} {:>8} {:>8}\n",
                r.accelerator,
                r.isa,
                match r.pool_start {
                    Some(PoolStart::Cold) => format!("{}c", r.threads),
                    _ => r.threads.to_string(),
                },
                r.build_ms,
                human_bytes(r.bytes),
                r.mrays_median,
                format!("({:.2}-{:.2})", r.mrays_min, r.mrays_max),
                r.kernel_mrays_median
                    .map_or(String::new(), |k| format!("{k:.2}")),
                r.camera_mrays_median
                    .map_or(String::new(), |k| format!("{k:.2}")),
                match r.scaling {
                    Some(x) if x.is_finite() => format!("{x:.2}x"),
                    Some(_) => "-".into(),
                    None => String::new(),
                },
                pct(r.hitmiss_disagree),
                pct(r.wrong_triangle),
                sci(r.t_err_max),
                sci(r.t_err_p999),
                sci(r.t_err_mean),
            ));
        }
    }
    out
}

/// The accelerator `--accel auto` takes when no report is at hand, for the
/// ISA this build targets and rays of the given coherence, with the reason:
/// the fastest watertight row on the user's call in the report runs that
/// papers.md gives for that ISA (primary rays for coherent, bounce rays for
/// incoherent). Never the scalar BVH, which every packet kernel beats.
pub fn auto_default(coherent: bool) -> (&'static str, &'static str) {
    match (crate::isa(), coherent) {
        ("avx512", true) => (
            "bvh2-sah-sign-packet256x16-wt",
            "256-ray packets of 16 lanes led the AVX-512 primary-ray rows",
        ),
        ("avx512", false) => (
            "bvh16-sah-sign-soa-wt",
            "the 16-wide BVH with SoA triangle blocks led the watertight AVX-512 bounce-ray rows on four protocol meshes and was within 2% on the fifth",
        ),
        (_, true) => (
            "bvh2-sah-sign-packet256x8-wt",
            "256-ray packets of 8-lane chunks led the AVX2 primary-ray rows",
        ),
        (_, false) => (
            "bvh2-sah-sign-packet8-wt",
            "8-lane packets: without AVX-512 compress, packed leaves lose",
        ),
    }
}

/// The largest error share `--accel auto` accepts: f32 rounding at
/// silhouette edges, not a wrong traversal.
pub const AUTO_MAX_ERROR: f64 = 1e-4;

/// Picks, from earlier report rows, the fastest volley accelerator for rays
/// of the given coherence (primary rows for coherent, bounce rows for
/// incoherent), among rows whose hit/miss and wrong-triangle shares are each
/// at most [`AUTO_MAX_ERROR`]; preferring rows of `scene` when there are any.
pub fn pick_fastest(rows: &[Row], coherent: bool, scene: &str) -> Option<String> {
    let set = if coherent { "primary" } else { "bounce" };
    let ok = |r: &&Row| {
        r.rays == set
            && !is_comparison(&r.accelerator)
            && r.hitmiss_disagree <= AUTO_MAX_ERROR
            && r.wrong_triangle <= AUTO_MAX_ERROR
            && r.mrays_median.is_finite()
    };
    let best = |it: Vec<&Row>| {
        it.into_iter()
            .max_by(|a, b| a.mrays_median.total_cmp(&b.mrays_median))
            .map(|r| r.accelerator.clone())
    };
    let same: Vec<&Row> = rows
        .iter()
        .filter(ok)
        .filter(|r| r.scene == scene)
        .collect();
    if !same.is_empty() {
        return best(same);
    }
    best(rows.iter().filter(ok).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(threads: usize, pool_start: Option<PoolStart>) -> Row {
        Row {
            scene: "bunny".into(),
            rays: "primary".into(),
            accelerator: "bvh2-sah-sign-packet16-wt".into(),
            isa: "avx512".into(),
            threads,
            pool_start,
            ramp_up_ms: 5.0,
            count: 921_600,
            build_ms: 95.5,
            bytes: 5_000_000,
            mrays_median: 40.5,
            mrays_min: 30.25,
            mrays_max: 45.75,
            kernel_mrays_median: Some(50.5),
            camera_mrays_median: None,
            scaling: (threads > 1).then_some(1.75),
            hitmiss_disagree: 0.0,
            wrong_triangle: 1e-6,
            t_err_max: 2.5e-6,
            t_err_mean: 1.5e-8,
            t_err_p999: 4.0e-7,
        }
    }

    #[test]
    fn json_rows_read_back_with_their_pool_start() {
        let ms = Duration::from_millis;
        for r in [
            row(1, None),
            row(1, None).with_start(PoolStart::Hot, ms(0)),
            row(2, Some(PoolStart::Hot)).with_start(PoolStart::Hot, ms(2)),
            row(2, Some(PoolStart::Cold)).with_start(PoolStart::Cold, ms(5)),
        ] {
            let v = r.to_json();
            assert_eq!(
                v["pool_start"].as_str(),
                r.pool_start.map(PoolStart::name),
                "{v}"
            );
            assert_eq!(v["ramp_up_ms"].as_f64(), Some(r.ramp_up_ms), "{v}");
            assert_eq!(Row::from_json(&v), Some(r));
        }
    }

    #[test]
    fn rows_written_before_ramp_up_and_scaling_read_back_without_them() {
        let mut v = row(2, Some(PoolStart::Hot)).to_json();
        let obj = v.as_object_mut().unwrap();
        obj.remove("ramp_up_ms");
        obj.remove("scaling");
        let r = Row::from_json(&v).expect("an older row reads back");
        assert_eq!((r.ramp_up_ms, r.scaling), (0.0, None));
    }

    #[test]
    fn pool_start_is_kept_only_for_several_threads() {
        let ramp = Duration::from_millis(3);
        let one = row(1, None).with_start(PoolStart::Cold, ramp);
        assert_eq!((one.pool_start, one.ramp_up_ms), (None, 0.0));
        let one = row(1, None).with_start(PoolStart::Hot, ramp);
        assert_eq!((one.pool_start, one.ramp_up_ms), (None, 3.0));
        let two = row(2, Some(PoolStart::Hot)).with_start(PoolStart::Cold, ramp);
        assert_eq!(
            (two.pool_start, two.ramp_up_ms),
            (Some(PoolStart::Cold), 0.0)
        );
    }

    #[test]
    fn scaling_is_shown_for_rows_on_several_threads() {
        let t = table(&[row(1, None), row(2, Some(PoolStart::Hot))]);
        let lines: Vec<&str> = t.lines().filter(|l| l.contains(" avx512 ")).collect();
        assert_eq!(lines.len(), 2, "{t}");
        assert!(!lines[0].contains("1.75x"), "{t}");
        assert!(lines[1].contains(" 1.75x "), "{t}");
    }

    #[test]
    fn cold_rows_are_marked_in_the_table() {
        let t = table(&[row(1, None), row(2, Some(PoolStart::Cold))]);
        assert!(t.lines().any(|l| l.contains(" 2c ")), "{t}");
        assert!(t.lines().any(|l| l.contains("avx512   1 ")), "{t}");
    }
}
