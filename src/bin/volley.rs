//! The `volley` command-line tool: a thin layer over the library.

use clap::{Parser, Subcommand, ValueEnum};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write as _;
use std::path::Path;
use std::path::PathBuf;
use std::process::ExitCode;
use volley::accel::{
    AccelSpec, BvhSpec, BvhTraversal, PrimKind, build_accelerator, parse_accelerator, registry,
};
use volley::bvh::{BuildParams, Builder};
use volley::measure;
use volley::protocol::{self, RaySet};
use volley::ray::Ray;
use volley::render::shade::Shade;
use volley::report::{self, Row, SceneReference, run};
use volley::scene::{self, Scene};

#[derive(Parser)]
#[command(
    name = "volley",
    version,
    about = "Ray-packet traversal of sign-ordered BVHs and grids, measured against an f64 reference",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in scenes (a path to any .obj file works wherever a scene name does).
    Scenes {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Build accelerators over a scene and print their statistics side by side.
    Stats {
        /// Scene name, or path to an OBJ file or a .scene file of instances.
        #[arg(long, default_value = scene::DEFAULT_SCENE)]
        scene: String,
        /// Accelerator names (repeatable, several after one flag, or separated by
        /// commas); default: both BVH builders.
        #[arg(long, num_args = 1.., value_delimiter = ',')]
        accel: Vec<String>,
        /// Largest number of primitives per leaf [default: 4]; not for the
        /// packed-leaf accelerators (`…p`), which build leaves of up to 16.
        #[arg(long)]
        leaf_size: Option<usize>,
        /// Also trace the scene's protocol primary rays once and print the work per
        /// ray (nodes, tests, SIMD utilization).
        #[arg(long)]
        work: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Render an image of a scene's protocol camera.
    Render(RenderArgs),
    /// Run every accelerator on scenes and ray sets: throughput beside error against the f64 reference.
    Report(ReportArgs),
    /// Write the protocol's primary and bounce ray sets of a scene as .rays files.
    Rays {
        /// Scene name, or path to an OBJ file or a .scene file of instances.
        #[arg(long, default_value = scene::DEFAULT_SCENE)]
        scene: String,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Trace a .rays file and print its throughput (and its error against the f64 reference).
    Trace(TraceArgs),
    /// Write a scene's triangles as OBJ, so other tracers load the very same triangles.
    Export {
        /// Scene name, or path to an OBJ file or a .scene file of instances.
        #[arg(long)]
        scene: String,
        /// Output .obj file (for an instanced scene, a .scene file, its meshes written beside it).
        #[arg(long)]
        out: PathBuf,
    },
}

/// `volley render`.
#[derive(clap::Args)]
struct RenderArgs {
    /// Scene name, or path to an OBJ file or a .scene file of instances.
    #[arg(long, default_value = scene::DEFAULT_SCENE)]
    scene: String,
    /// Accelerator name [default: bvh2-sah-sign-scalar, or objects-auto-wt on an
    /// instanced scene].
    #[arg(long)]
    accel: Option<String>,
    /// Output PNG file.
    #[arg(long)]
    out: PathBuf,
    /// What to shade.
    #[arg(long, value_enum, default_value_t = Shading::Normals)]
    shade: Shading,
    /// Image width and height.
    #[arg(long, default_value_t = 1280)]
    width: u32,
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Ambient-occlusion samples per pixel.
    #[arg(long, default_value_t = 16)]
    ao_samples: u32,
    /// Cost images: the value drawn in the top colour (give the same to
    /// several images to compare them). Default: the image's 99.5th
    /// percentile rounded up to 1, 2 or 5 times a power of ten (1 for
    /// lanes).
    #[arg(long)]
    cost_max: Option<f64>,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    json: bool,
}

/// `volley report` (and `volley report --stress`).
#[derive(clap::Args)]
struct ReportArgs {
    /// Scene names or OBJ paths (repeatable, several after one flag, or separated by
    /// commas); `all` adds the five protocol meshes to the default scene.
    #[arg(long, num_args = 1.., value_delimiter = ',', default_value = scene::DEFAULT_SCENE)]
    scene: Vec<String>,
    /// Ray sets: `primary`, `bounce`, `both`, `refract` (primary rays that hit a
    /// dielectric, refracted into it: scenes with dielectrics only), or a `.rays` file
    /// (repeatable, several after one flag, or separated by commas).
    #[arg(long, num_args = 1.., value_delimiter = ',', default_value = "both")]
    rays: Vec<String>,
    /// Accelerator names (repeatable, several after one flag, or separated by commas).
    /// Default: the report's default set (every scalar builder and order, the packet
    /// widths, shapes and hybrid thresholds, both triangle tests, three grids, and the
    /// comparison rows); `all`: every accelerator this build has (see --list).
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    accel: Vec<String>,
    /// Tracing threads (1: the calling thread alone). Several counts (`--threads 1,2`
    /// or `--threads 1 2`) give one row per count, measured side by side.
    #[arg(long, num_args = 1.., value_delimiter = ',', default_value = "1")]
    threads: Vec<usize>,
    /// When a run on more than one thread starts its clock: `hot`, once every
    /// worker is running (a renderer's steady state); `cold`, before the work is
    /// handed to the sleeping pool, so waking it is timed too (rows marked `2c`),
    /// and no run, on one thread or several, takes a ramp-up.
    #[arg(long, default_value = "hot", value_parser = ["hot", "cold"])]
    pool_start: String,
    /// Milliseconds every tracing thread spins before each timed run starts its
    /// clock, so it runs at speed as a renderer's threads do (an idle vCPU runs
    /// slower for a while after it wakes); 0 for none. Not with --pool-start cold.
    #[arg(long)]
    ramp_up_ms: Option<u64>,
    /// Timed runs per accelerator (the median is the score; at least 5).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Rows (accelerator × thread count) measured side by side, each taking its runs
    /// in turn, so that ratios between them share the machine's load; more rows hold
    /// more structures and hits in memory at once. Rows beyond it form further
    /// batches, measured after. Default: 24.
    #[arg(long)]
    side_by_side: Option<usize>,
    /// Write the rows as JSON (PROTOCOL.md's report rows) to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw error against Mrays/s to this .svg or .png file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print the stable accelerator names and exit.
    #[arg(long)]
    list: bool,
    /// Run the numerical-stability stress cases instead of scenes: closed meshes
    /// hit at shared vertices and edges, extreme offsets and scales, grazing,
    /// sliver and degenerate triangles, bounce origins, invalid rays. Prints
    /// leaks and self-hits beside the error and throughput columns.
    #[arg(long)]
    stress: bool,
    /// With --stress: the cases' size, `large` (over 10^7 rays in all) or
    /// `small` (the size the tests run).
    #[arg(long, default_value = "large", value_parser = ["small", "large"])]
    stress_size: String,
    /// With --stress: only the cases whose name starts with this (repeatable, several
    /// after one flag, or separated by commas).
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    case: Vec<String>,
    /// Measure the start cost instead of scenes' throughput: what a ray that begins
    /// inside the scene pays before its first primitive test, in every object
    /// structure, on triangle soups of --sizes triangles (uniform origins) and at the
    /// bounce origins of --scene. Takes --scene, --runs, --json and --plot.
    #[arg(long, conflicts_with = "stress")]
    start_cost: bool,
    /// With --start-cost: the soups' sizes in triangles (default 1000, 10000,
    /// 100000, 1000000).
    #[arg(long, num_args = 1.., value_delimiter = ',', requires = "start_cost")]
    sizes: Vec<usize>,
}

/// `volley trace`.
#[derive(clap::Args)]
struct TraceArgs {
    /// Scene name, or path to an OBJ file or a .scene file of instances.
    #[arg(long, default_value = scene::DEFAULT_SCENE)]
    scene: String,
    /// The .rays file.
    #[arg(long)]
    rays: PathBuf,
    /// Accelerator name, or `auto` for the fastest the report found for this kind of ray.
    #[arg(long, default_value = "auto")]
    accel: String,
    /// Report JSON that `--accel auto` chooses from.
    #[arg(long, default_value = "volley-report.json")]
    report: PathBuf,
    /// Write the hits as a .hits file.
    #[arg(long)]
    hits: Option<PathBuf>,
    /// Tracing threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed runs (median quoted).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Write the report row as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Print up to N rays that disagree with the reference, worst first.
    #[arg(long, default_value_t = 0)]
    explain: usize,
}

#[derive(Clone, Copy, ValueEnum)]
enum Shading {
    /// Geometric normal as colour.
    Normals,
    /// Ambient occlusion with cosine-weighted any-hit rays.
    Ao,
    /// Cost image: traversal steps per pixel's ray (node box tests of a BVH,
    /// cells of a grid), as the accelerator's fast path traces the image.
    CostSteps,
    /// Cost image: primitive tests per pixel's ray.
    CostPrims,
    /// Cost image: SIMD utilization of the register that traced the
    /// pixel's ray (packet accelerators).
    CostLanes,
}

impl Shading {
    fn cost(self) -> Option<volley::render::cost::CostKind> {
        use volley::render::cost::CostKind;
        match self {
            Shading::Normals | Shading::Ao => None,
            Shading::CostSteps => Some(CostKind::Steps),
            Shading::CostPrims => Some(CostKind::Prims),
            Shading::CostLanes => Some(CostKind::Lanes),
        }
    }
}

/// Ends the program quietly when stdout is closed under it (`volley stats |
/// head`): `println!` panics on a broken pipe, and a command-line tool
/// should stop there as if it had been told to, not print a panic. Every
/// other panic goes to the default hook.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.starts_with("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info)
    }));
}

fn main() -> ExitCode {
    quiet_on_closed_stdout();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("volley: error: {e}");
            ExitCode::FAILURE
        }
    }
}

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenes { json } => cmd_scenes(json),
        Command::Stats {
            scene,
            accel,
            leaf_size,
            work,
            json,
        } => cmd_stats(&scene, &accel, leaf_size, work, json),
        Command::Render(args) => match args.shade.cost() {
            Some(kind) => cmd_render_cost(&args, kind),
            None => cmd_render(&args),
        },
        Command::Export { scene, out } => cmd_export(&scene, &out),
        Command::Report(args) if args.stress => cmd_stress(&args),
        Command::Report(args) if args.start_cost => cmd_start_cost(&args),
        Command::Report(args) => cmd_report(&args),
        Command::Rays { scene, out } => cmd_rays(&scene, &out),
        Command::Trace(args) => cmd_trace(&args),
    }
}

fn cmd_scenes(json: bool) -> Result<()> {
    let list = scene::scenes();
    if json {
        let rows: Vec<_> = list
            .iter()
            .map(|s| {
                serde_json::json!({
                    "name": s.name, "source": s.source, "description": s.description,
                    "procedural": s.procedural,
                    "eye": s.camera.eye.to_array(), "look_at": s.camera.look_at.to_array(),
                    "vfov": s.camera.vfov_deg,
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<14} {:<20} {:<28} {:<28} {:>5}  description",
        "scene", "source", "eye", "look_at", "fov"
    );
    for s in list {
        let v = |v: Vec3| format!("({}, {}, {})", v.x, v.y, v.z);
        println!(
            "{:<14} {:<20} {:<28} {:<28} {:>5}  {}{}",
            s.name,
            s.source,
            v(s.camera.eye),
            v(s.camera.look_at),
            s.camera.vfov_deg,
            s.description,
            if s.name == scene::DEFAULT_SCENE {
                " (default)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

/// The accelerator used on an instanced scene when none is named.
const INSTANCED_DEFAULT: &str = "objects-auto-wt";

/// The accelerator a command uses when none is named: `flat` on a scene
/// that is one list of primitives, [`INSTANCED_DEFAULT`] on an instanced one.
fn default_accel(scene: &Scene, flat: &str) -> String {
    if scene.is_instanced() {
        INSTANCED_DEFAULT.to_string()
    } else {
        flat.to_string()
    }
}

/// What a scene holds, for a header line.
fn describe(scene: &Scene) -> String {
    if scene.is_instanced() {
        format!(
            "{} mesh triangles in {} mesh{}, {} instances: {} triangles placed",
            scene.primitive_count(),
            scene.object_spans().len(),
            if scene.object_spans().len() == 1 {
                ""
            } else {
                "es"
            },
            scene.instances.len(),
            scene.world_primitive_count()
        )
    } else {
        format!("{} {} primitives", scene.primitive_count(), scene.kind())
    }
}

fn load(name: &str) -> Result<Scene> {
    Ok(scene::load_scene(name)?)
}

fn cmd_stats(
    scene_name: &str,
    accels: &[String],
    leaf_size: Option<usize>,
    work: bool,
    json: bool,
) -> Result<()> {
    let scene = load(scene_name)?;
    let names: Vec<String> = if accels.is_empty() && scene.is_instanced() {
        vec![INSTANCED_DEFAULT.to_string()]
    } else if accels.is_empty() {
        Builder::ALL
            .iter()
            .map(|b| format!("bvh2-{}-sign-scalar", b.name()))
            .collect()
    } else {
        accels.to_vec()
    };
    if leaf_size == Some(0) {
        return Err("--leaf-size must be at least 1".into());
    }
    if let Some(n) = leaf_size {
        // Packed-leaf accelerators build their own tree (leaves of up to
        // `PACKED_LEAF_SIZE`), so a leaf size would be silently ignored.
        for name in &names {
            let packed = matches!(
                parse_accelerator(name, scene.kind())?,
                AccelSpec::Bvh(BvhSpec {
                    traversal: BvhTraversal::LargePacket { packed: true, .. },
                    ..
                })
            );
            if packed {
                return Err(format!(
                    "--leaf-size {n} does not apply to '{name}', which builds leaves of up to {} primitives",
                    volley::bvh::PACKED_LEAF_SIZE
                )
                .into());
            }
        }
    }
    let params = BuildParams {
        max_leaf_size: leaf_size.unwrap_or(BuildParams::default().max_leaf_size),
        ..BuildParams::default()
    };
    let mut built = Vec::new();
    for n in &names {
        built.push(build_accelerator(n, &scene, params)?);
    }
    let mut columns: Vec<Vec<(&'static str, String)>> = built.iter().map(|a| a.stats()).collect();
    let mut works = vec![volley::work::WorkSummary::default(); built.len()];
    if work {
        let rays = protocol::primary_rays(&scene);
        let soa = volley::packet::RaySoA::new(&rays, Some(protocol::WIDTH as usize));
        let stream = volley::packet::RayStream::new(&rays, &soa);
        for ((a, c), w) in built.iter().zip(columns.iter_mut()).zip(works.iter_mut()) {
            *w = a.work(&stream, Some(protocol::WIDTH as usize));
            c.extend(w.figures.iter().map(|(k, f)| (*k, f.text())));
        }
    }
    // Columns may have different rows: print the union, in first-seen order.
    let mut keys: Vec<&'static str> = Vec::new();
    for c in &columns {
        for (k, _) in c {
            if !keys.contains(k) {
                keys.push(k);
            }
        }
    }
    if json {
        let rows: Vec<_> = built
            .iter()
            .zip(&columns)
            .zip(&works)
            .map(|((a, c), w)| {
                let mut m = serde_json::Map::new();
                m.insert("scene".into(), scene.name.clone().into());
                m.insert("accelerator".into(), a.name().into());
                m.insert("isa".into(), volley::isa().into());
                let key = |k: &str| k.replace(' ', "_").to_lowercase();
                for (k, v) in c {
                    let val = v
                        .parse::<f64>()
                        .map(serde_json::Value::from)
                        .unwrap_or_else(|_| v.clone().into());
                    m.insert(key(k), val);
                }
                // Work figures as numbers: counts per ray, shares in [0, 1].
                for (k, f) in &w.figures {
                    m.insert(key(k), f.value().into());
                }
                let decisions = a.decisions();
                if !decisions.is_empty() {
                    let objects: Vec<serde_json::Value> = decisions
                        .iter()
                        .map(|d| {
                            let mut o = serde_json::Map::new();
                            o.insert("object".into(), d.object.clone().into());
                            o.insert("chosen".into(), d.chosen.clone().into());
                            o.insert("reason".into(), d.reason.clone().into());
                            for (k, v) in &d.figures {
                                o.insert(key(k), v.clone().into());
                            }
                            serde_json::Value::Object(o)
                        })
                        .collect();
                    m.insert("objects".into(), objects.into());
                }
                serde_json::Value::Object(m)
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "scene {} ({}), isa {}",
        scene.name,
        describe(&scene),
        volley::isa()
    );
    let width = built
        .iter()
        .map(|a| a.name().len())
        .max()
        .unwrap_or(10)
        .max(14)
        + 2;
    let key_width = keys.iter().map(|k| k.chars().count()).max().unwrap_or(0) + 2;
    print!("{:<key_width$}", "");
    for a in &built {
        print!("{:>width$}", a.name());
    }
    println!();
    for key in keys {
        print!("{key:<key_width$}");
        for c in &columns {
            let v = c
                .iter()
                .find(|(k, _)| *k == key)
                .map_or("-", |(_, v)| v.as_str());
            print!("{v:>width$}");
        }
        println!();
    }
    for a in &built {
        let decisions = a.decisions();
        if decisions.is_empty() {
            continue;
        }
        println!("\n{}: the structure of each object", a.name());
        for d in decisions {
            println!("  {}: {} ({})", d.object, d.chosen, d.reason);
            for (k, v) in &d.figures {
                println!("    {k}: {v}");
            }
        }
    }
    Ok(())
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn cmd_render(args: &RenderArgs) -> Result<()> {
    let RenderArgs {
        scene: scene_name,
        accel: accel_name,
        out,
        shade,
        width,
        height,
        ao_samples,
        json,
        ..
    } = args;
    let (shade, width, height, ao_samples, json) = (*shade, *width, *height, *ao_samples, *json);
    if width == 0 || height == 0 {
        return Err("image width and height must be at least 1".into());
    }
    let scene = load(scene_name)?;
    let accel_name = &accel_name
        .clone()
        .unwrap_or_else(|| default_accel(&scene, "bvh2-sah-sign-scalar"));
    let accel = build_accelerator(accel_name, &scene, BuildParams::default())?;
    let bar = progress(height as u64, "render");
    if json {
        bar.finish_and_clear();
    }
    let shade = match shade {
        Shading::Ao => Shade::AmbientOcclusion {
            samples: ao_samples,
        },
        _ => Shade::Normals,
    };
    let start = std::time::Instant::now();
    let on_row = || {
        if !json {
            bar.inc(1)
        }
    };
    let shaded =
        volley::render::shade::render(&scene, accel.as_ref(), (width, height), shade, on_row);
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let img = image::RgbImage::from_raw(width, height, shaded.rgb)
        .ok_or("internal error: image buffer has the wrong size")?;
    img.save(out)
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    let hit_count = shaded.hits;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "scene": scene.name, "accelerator": accel.name(), "isa": volley::isa(),
                "out": out.display().to_string(), "width": width, "height": height,
                "hits": hit_count, "seconds": secs,
            })
        );
    } else {
        println!(
            "wrote {} ({}x{}, {} of {} primary rays hit, {:.2} s, {}, {} threads, isa {})",
            out.display(),
            width,
            height,
            hit_count,
            width as u64 * height as u64,
            secs,
            accel.name(),
            rayon::current_num_threads(),
            volley::isa()
        );
    }
    Ok(())
}

/// A cost image ([`volley::render::cost`]): the work per pixel of the
/// accelerator's fast path over the camera's image (tiles for packets), one
/// thread, counters on.
fn cmd_render_cost(args: &RenderArgs, kind: volley::render::cost::CostKind) -> Result<()> {
    let RenderArgs {
        scene: scene_name,
        accel: accel_name,
        out,
        width,
        height,
        cost_max,
        json,
        ..
    } = args;
    let (width, height, cost_max, json) = (*width, *height, *cost_max, *json);
    use volley::render::cost::{self, CostSummary};
    if width == 0 || height == 0 {
        return Err("image width and height must be at least 1".into());
    }
    if let Some(m) = cost_max
        && !(m.is_finite() && m > 0.0)
    {
        return Err(format!("--cost-max must be a positive number, not {m}").into());
    }
    let scene = load(scene_name)?;
    let accel_name = &accel_name
        .clone()
        .unwrap_or_else(|| default_accel(&scene, "bvh2-sah-sign-scalar"));
    let accel = build_accelerator(accel_name, &scene, BuildParams::default())?;
    let rays = scene.camera.basis(width, height).rays();
    let stream = volley::packet::RayStream::of_rays(&rays);
    let work = accel
        .work_per_ray(&stream, Some(width as usize))
        .ok_or_else(|| {
            format!(
                "{} does not count its work: cost images need one of volley's accelerators",
                accel.name()
            )
        })?;
    let values = kind.values(&work)?;
    let summary = CostSummary::of(values, kind, cost_max);
    let what = kind.describe(&work);
    let title = format!("{} on {}", accel.name(), scene.name);
    cost::write_png(out, values, (width, height), &summary, &what, &title)?;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "scene": scene.name, "accelerator": accel.name(), "isa": volley::isa(),
                "out": out.display().to_string(), "width": width, "height": height,
                "shade": format!("{kind:?}").to_lowercase(), "counts": what,
                "rays": values.len(), "sum": summary.sum, "mean": summary.mean,
                "max": summary.max, "scale_max": summary.scale_max,
                "above_scale": summary.above_scale, "no_value": summary.no_value,
            })
        );
    } else {
        println!(
            "wrote {} ({}x{} and legend; {what}: mean {:.2}, max {}, scale 0-{}, {} pixels above; {}, isa {})",
            out.display(),
            width,
            height,
            summary.mean,
            summary.max,
            summary.scale_max,
            summary.above_scale,
            accel.name(),
            volley::isa()
        );
    }
    Ok(())
}

fn cmd_export(scene_name: &str, out: &std::path::Path) -> Result<()> {
    let scene = load(scene_name)?;
    if scene.is_instanced() {
        return export_instanced(&scene, out);
    }
    let tris = scene.to_triangles();
    let file =
        std::fs::File::create(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    // A sphere scene's tessellation has other ids than its spheres: its
    // objects are not written.
    let objects = if scene.triangles().is_some() {
        &scene.objects[..]
    } else {
        &[]
    };
    // Dielectrics keep their mark through a material library beside the
    // OBJ file.
    let mtl = objects
        .iter()
        .any(|o| o.dielectric)
        .then(|| out.with_extension("mtl"));
    let mtllib = mtl
        .as_ref()
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned());
    scene::write_obj_objects(&tris, objects, mtllib.as_deref(), &mut w)
        .and_then(|()| w.flush())
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    println!("wrote {} ({} triangles)", out.display(), tris.len());
    if let Some(mtl) = mtl {
        let file = std::fs::File::create(&mtl)
            .map_err(|e| format!("cannot create {}: {e}", mtl.display()))?;
        let mut w = std::io::BufWriter::new(file);
        scene::write_materials(&mut w)
            .and_then(|()| w.flush())
            .map_err(|e| format!("cannot write {}: {e}", mtl.display()))?;
        println!("wrote {} (the dielectrics' material)", mtl.display());
    }
    Ok(())
}

/// An instanced scene as a `.scene` file at `out` and one OBJ per mesh
/// beside it (`<stem>.<mesh>.obj`): its world is too big for one OBJ.
fn export_instanced(scene: &Scene, out: &Path) -> Result<()> {
    if !out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("scene"))
    {
        return Err(format!(
            "{}: scene {} is instanced ({} instances, {} triangles placed); export writes it as a .scene file and one OBJ per mesh, so give a path ending in .scene",
            out.display(),
            scene.name,
            scene.instances.len(),
            scene.world_primitive_count()
        )
        .into());
    }
    let stem = out
        .file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
    let dir = out.parent().unwrap_or(Path::new(""));
    let mut files = Vec::new();
    for span in scene.object_spans() {
        let file = format!("{stem}.{}.obj", scene::instanced::mesh_word(&span.name));
        let path = dir.join(&file);
        let tris = scene::instanced::mesh_triangles(scene, &span);
        let f = std::fs::File::create(&path)
            .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        scene::write_obj(tris, &mut std::io::BufWriter::new(f))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {} ({} triangles)", path.display(), tris.len());
        files.push(file);
    }
    write_text(out, &scene::instanced::scene_text(scene, &files))?;
    println!(
        "wrote {} ({} instances of {} meshes)",
        out.display(),
        scene.instances.len(),
        files.len()
    );
    Ok(())
}

/// The five protocol mesh scenes, in PROTOCOL.md's order.
const PROTOCOL_SCENES: [&str; 5] = ["bunny", "kitchen", "cornell", "teapot", "ogre"];

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()).into())
}

fn cmd_report(args: &ReportArgs) -> Result<()> {
    let (pool_start, ramp_up) = match (args.pool_start == "cold", args.ramp_up_ms) {
        (true, Some(ms)) if ms > 0 => {
            return Err(format!(
                "--ramp-up-ms {ms}: --pool-start cold times every run as a caller meets it, with no ramp-up"
            )
            .into());
        }
        (true, _) => (measure::PoolStart::Cold, std::time::Duration::ZERO),
        (false, ms) => (
            measure::PoolStart::Hot,
            ms.map_or(measure::RAMP_UP, std::time::Duration::from_millis),
        ),
    };
    if args.list {
        for (kind, what) in [
            (PrimKind::Triangle, "triangle"),
            (PrimKind::Sphere, "sphere"),
        ] {
            println!("{what} scenes:");
            for n in registry().names(kind) {
                println!("  {n}");
            }
        }
        let left_out =
            registry().left_out(PrimKind::Triangle) + registry().left_out(PrimKind::Sphere);
        if left_out > 0 {
            eprintln!(
                "{left_out} more names of the full matrix are left out of this build (cargo feature `full-matrix`)"
            );
        }
        return Ok(());
    }
    let mut threads = args.threads.clone();
    let mut seen = std::collections::HashSet::new();
    threads.retain(|t| seen.insert(*t));
    let mut names: Vec<String> = Vec::new();
    for s in &args.scene {
        if s == "all" {
            names.push(scene::DEFAULT_SCENE.to_string());
            names.extend(PROTOCOL_SCENES.iter().map(|s| s.to_string()));
        } else {
            names.push(s.clone());
        }
    }
    names.dedup();
    let mut sets = Vec::new();
    let mut files = Vec::new();
    for r in &args.rays {
        match r.as_str() {
            "primary" => sets.push(RaySet::Primary),
            "bounce" => sets.push(RaySet::Bounce),
            "refract" => sets.push(RaySet::Refract),
            "both" => sets.extend(RaySet::ALL),
            f => files.push(PathBuf::from(f)),
        }
    }
    // Load everything first, so a bad name fails before any long work.
    let loaded: Vec<Scene> = names.iter().map(|n| load(n)).collect::<Result<_>>()?;
    let file_rays: Vec<(String, Vec<Ray>)> = files
        .iter()
        .map(|f| {
            let name = f.file_name().map_or_else(
                || f.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            Ok((name, protocol::read_rays(f)?))
        })
        .collect::<Result<_>>()?;
    let plan = run::Plan {
        scenes: &loaded,
        sets: &sets,
        files: &file_rays,
        accels: &args.accel,
        threads: &threads,
        pool_start,
        ramp_up,
        runs: args.runs,
        side_by_side: args.side_by_side.unwrap_or(run::SIDE_BY_SIDE),
    };
    plan.validate()?;
    eprintln!(
        "volley report: built for {}; {}",
        volley::isa(),
        volley::build_profile()
    );
    eprintln!(
        "volley report: isa {}, threads {}{}, {} runs each, taken in turn by up to {} rows",
        volley::isa(),
        threads
            .iter()
            .map(|t| t.to_string())
            .collect::<Vec<_>>()
            .join(","),
        if threads.iter().any(|&t| t > 1) {
            format!(" (pool start {})", pool_start.name())
        } else {
            String::new()
        },
        plan.runs,
        plan.side_by_side.max(threads.len()),
    );
    let mut bar: Option<ProgressBar> = None;
    let rows = plan.run(|p| match p {
        run::Progress::Reference { scene } => eprintln!("{scene}: computing reference hits ..."),
        run::Progress::NoRays { scene, set } => eprintln!(
            "{scene}: no {} rays: {}",
            set.name(),
            match set {
                RaySet::Refract => "no primary ray hits an object marked as a dielectric",
                _ => "bounce rays need a triangle scene",
            }
        ),
        run::Progress::Scene { scene, rows } => bar = Some(progress(rows as u64, scene)),
        run::Progress::Batch { scene, names } => {
            if let Some(b) = &bar {
                b.set_message(format!("{scene} {}", names.join(" ")));
            }
        }
        run::Progress::Measured { rows } => {
            if let Some(b) = &bar {
                b.inc(rows as u64);
            }
        }
        run::Progress::SceneDone => {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
        }
    })?;
    // Tables grouped by scene and ray set.
    print!("{}", report::table(&rows));
    print!("\n{}", plan.footnotes());
    if let Some(path) = &args.json {
        write_text(path, &report::to_json(&rows))?;
        eprintln!("wrote {} rows to {}", rows.len(), path.display());
    }
    if let Some(path) = &args.plot {
        for written in report::plot::write(&rows, path)? {
            eprintln!("wrote {}", written.display());
        }
    }
    Ok(())
}

/// `volley report --start-cost`: every object structure's start cost on
/// soups and at scenes' bounce origins, as a table, JSON rows and a figure.
fn cmd_start_cost(args: &ReportArgs) -> Result<()> {
    use volley::report::start;
    let ReportArgs {
        scene: scenes,
        rays,
        accel,
        threads,
        runs,
        json,
        plot,
        list,
        side_by_side,
        case,
        sizes,
        ..
    } = args;
    if !accel.is_empty()
        || *list
        || side_by_side.is_some()
        || !case.is_empty()
        || rays != &["both"]
        || threads != &[1]
    {
        return Err(
            "--start-cost measures every object structure on one thread: --accel, --rays, \
             --threads, --list, --side-by-side and --case do not apply"
                .into(),
        );
    }
    if *runs < 5 {
        return Err(format!("--runs {runs}: the protocol asks for at least 5 runs").into());
    }
    let sizes = if sizes.is_empty() {
        start::DEFAULT_SIZES.to_vec()
    } else {
        sizes.clone()
    };
    if let Some(&bad) = sizes.iter().find(|&&n| n == 0) {
        return Err(format!("--sizes {bad}: a soup needs at least one triangle").into());
    }
    let scenes = scenes
        .iter()
        .map(|name| load(name))
        .collect::<Result<Vec<_>>>()?;
    for s in &scenes {
        start::check_scene(s)?;
    }
    eprintln!(
        "volley report --start-cost: soups of {} triangles and the bounce origins of {}, isa {}, 1 thread, {runs} runs each",
        sizes
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        scenes
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        volley::isa()
    );
    let rows = start::run(&sizes, &scenes, *runs, |p| match p {
        start::Progress::Case { case, triangles } => {
            eprintln!("{case} ({triangles} triangles): building and tracing ...")
        }
        start::Progress::Row(_) => {}
    })?;
    print!("{}", start::table(&rows));
    println!(
        "(start: rays cut to 1e-6 of the diagonal; full: the same rays unbounded; median of {runs} runs, one thread, isa {})",
        volley::isa()
    );
    if let Some(path) = json {
        write_text(path, &start::to_json(&rows))?;
        eprintln!("wrote {} rows to {}", rows.len(), path.display());
    }
    if let Some(path) = plot {
        start::write_plot(&rows, path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// `volley report --stress`: the stress cases, their table and the totals
/// per accelerator. `ignored` holds the options that apply to scenes only.
fn cmd_stress(args: &ReportArgs) -> Result<()> {
    let ReportArgs {
        accel: accels,
        threads,
        runs,
        json,
        stress_size: size,
        case: cases,
        scene: scenes,
        rays,
        plot,
        list,
        side_by_side,
        ..
    } = args;
    let (runs, json, list, side_by_side) = (*runs, json.as_deref(), *list, *side_by_side);
    let (scenes, rays, accels, threads) = (&scenes[..], &rays[..], &accels[..], &threads[..]);
    if list
        || plot.is_some()
        || side_by_side.is_some()
        || scenes != [scene::DEFAULT_SCENE]
        || rays != ["both"]
    {
        return Err(
            "--stress runs its own cases: --scene, --rays, --plot, --list and \
             --side-by-side do not apply"
                .into(),
        );
    }
    if runs < 5 {
        return Err(format!("--runs {runs}: the protocol asks for at least 5 runs").into());
    }
    let threads = match threads {
        [0] => return Err("--threads must be at least 1".into()),
        [t] => *t,
        _ => return Err("--stress takes one --threads count".into()),
    };
    let names = match accels {
        [] => volley::stress::default_accelerators(),
        [a] if a == "all" => registry().names(PrimKind::Triangle),
        named => named.to_vec(),
    };
    for a in &names {
        parse_accelerator(a, PrimKind::Triangle)?;
    }
    let known = volley::stress::case_names();
    for c in cases {
        if !known.iter().any(|k| k.starts_with(c.as_str())) {
            return Err(format!(
                "--case {c}: no stress case starts with it; cases: {}",
                known.join(", ")
            )
            .into());
        }
    }
    let size = if size == "small" {
        volley::stress::StressSize::Small
    } else {
        volley::stress::StressSize::Large
    };
    eprintln!("volley report --stress: generating cases ...");
    let all: Vec<_> = volley::stress::cases(size)
        .into_iter()
        .filter(|c| cases.is_empty() || cases.iter().any(|p| c.name.starts_with(p.as_str())))
        .collect();
    let total: usize = all.iter().map(|c| c.rays.len()).sum();
    eprintln!(
        "volley report --stress: {} cases, {total} rays, isa {}, {threads} thread{}, {runs} runs each",
        all.len(),
        volley::isa(),
        if threads == 1 { "" } else { "s" },
    );
    let bar = progress((all.len() * names.len()) as u64, "stress");
    let rows = report::stress::run(&all, &names, runs, threads, |case, accel| {
        bar.set_message(format!("{case} {accel}"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    print!("{}", report::stress::table(&rows));
    println!(
        "\nTotals over all {} cases ({total} rays per accelerator):",
        all.len()
    );
    print!("{}", report::stress::summary(&rows));
    println!(
        "\nisa {}; Mrays/s is the median of {runs} runs; errors are against the f64 watertight reference; \
         leaks: must-hit rays that missed; self-hits: rays leaving a triangle that hit it.",
        volley::isa()
    );
    if let Some(path) = json {
        write_text(path, &report::stress::to_json(&rows))?;
        eprintln!("wrote {} rows to {}", rows.len(), path.display());
    }
    Ok(())
}

fn cmd_rays(scene_name: &str, out: &Path) -> Result<()> {
    let scene = load(scene_name)?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let reference = SceneReference::new(&scene);
    let sets = [RaySet::Primary, RaySet::Bounce, RaySet::Refract];
    for set in report::protocol_rays(&scene, &reference, &sets) {
        let path = out.join(format!("{}-{}.rays", scene.name, set.name));
        protocol::write_rays(&path, &set.rays)?;
        println!("wrote {} ({} rays)", path.display(), set.rays.len());
    }
    Ok(())
}

fn cmd_trace(args: &TraceArgs) -> Result<()> {
    let TraceArgs {
        scene: scene_name,
        rays: rays_path,
        accel: accel_name,
        report: report_path,
        hits,
        threads,
        runs,
        json,
        explain,
    } = args;
    let (threads, runs, explain) = (*threads, *runs, *explain);
    let (hits_path, json) = (hits.as_deref(), json.as_deref());
    if threads == 0 {
        return Err("--threads must be at least 1".into());
    }
    let scene = load(scene_name)?;
    if accel_name != "auto" {
        parse_accelerator(accel_name, scene.kind())?;
    }
    let rays = protocol::read_rays(rays_path)?;
    let name = if accel_name == "auto" {
        let coherent = run::looks_coherent(&rays);
        let kind = if coherent { "coherent" } else { "incoherent" };
        let from_report = std::fs::read_to_string(report_path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| {
                v.as_array()
                    .map(|a| a.iter().filter_map(Row::from_json).collect::<Vec<_>>())
            })
            .and_then(|rows| report::pick_fastest(&rows, coherent, &scene.name));
        match from_report {
            Some(n) => {
                eprintln!(
                    "auto: {n}, the fastest for {kind} rays in {}",
                    report_path.display()
                );
                n
            }
            None if scene.is_instanced() => {
                eprintln!(
                    "auto: {INSTANCED_DEFAULT}: {} is instanced, and only a two-level scene traces it",
                    scene.name
                );
                INSTANCED_DEFAULT.to_string()
            }
            None => {
                let (n, why) = report::auto_default(coherent);
                let n = if scene.triangles().is_some() {
                    n.to_string()
                } else {
                    // A sphere scene: the same kernel with the sphere test.
                    n.replace("-wt", "-sphere")
                };
                eprintln!(
                    "auto: {n} for {kind} rays on {}: {why} (no usable report at {}; `volley report --json {}` measures this machine)",
                    volley::isa(),
                    report_path.display(),
                    report_path.display()
                );
                n
            }
        }
    } else {
        accel_name.to_string()
    };
    let accel = build_accelerator(&name, &scene, BuildParams::default())?;
    let reference = SceneReference::new(&scene).hits(&rays);
    let m = measure::measure(
        accel.as_ref(),
        &rays,
        &reference,
        runs.max(1),
        threads,
        run::image_width_of(&rays),
    );
    let file = rays_path.file_name().map_or_else(
        || rays_path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let row = Row::new(&scene.name, &file, accel.as_ref(), threads, &m);
    print!("{}", report::table(std::slice::from_ref(&row)));
    if explain > 0 {
        explain_disagreements(&rays, &m.hits, &reference, explain);
    }
    if let Some(p) = hits_path {
        let flat;
        let hits = if scene.is_instanced() {
            flat = scene::instanced::world_ids(&scene, &m.hits)?;
            &flat
        } else {
            &m.hits
        };
        protocol::write_hits(p, hits)?;
        eprintln!("wrote {} hits to {}", m.hits.len(), p.display());
    }
    if let Some(p) = json {
        write_text(p, &report::to_json(std::slice::from_ref(&row)))?;
    }
    Ok(())
}

/// Prints the rays whose hits disagree with the reference, largest t error
/// (or hit/miss) first, with both hits' barycentrics, so a disagreement can
/// be told apart as edge rounding or a real error.
fn explain_disagreements(
    rays: &[Ray],
    hits: &[Option<volley::ray::Hit>],
    reference: &[Option<volley::reference::RefHit>],
    limit: usize,
) {
    use volley::score::{Agreement, classify};
    let mut bad: Vec<(f64, usize, Agreement)> = Vec::new();
    for (i, (h, r)) in hits.iter().zip(reference).enumerate() {
        match classify(h.as_ref(), r.as_ref()) {
            Agreement::BothMiss | Agreement::Agree { .. } => {}
            a @ Agreement::WrongTriangle { t_err } => bad.push((t_err, i, a)),
            a => bad.push((f64::INFINITY, i, a)),
        }
    }
    bad.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("{} rays disagree with the reference", bad.len());
    for (_, i, a) in bad.into_iter().take(limit) {
        let r = &rays[i];
        println!("ray {i}: {a:?}\n  origin {:?} dir {:?}", r.origin, r.dir);
        if let Some(h) = &hits[i] {
            println!(
                "  hit  prim {} t {:.9} (u {:.3e}, v {:.3e}, w {:.3e})",
                h.prim,
                h.t,
                h.u,
                h.v,
                1.0 - h.u - h.v
            );
        }
        if let Some(h) = &reference[i] {
            println!(
                "  ref  prim {} t {:.9} (b1 {:.3e}, b2 {:.3e}, b0 {:.3e})",
                h.prim,
                h.t,
                h.b1,
                h.b2,
                1.0 - h.b1 - h.b2
            );
        }
    }
}
