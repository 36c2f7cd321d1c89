//! A whole report as one library call: every accelerator built and
//! measured on every ray set of every scene, in batches whose rows take
//! their runs in turn, so ratios within a batch share the machine's load.
//! `volley report` is this call with its arguments parsed.

use super::{PreparedRays, Row, SceneReference, protocol_rays};
use crate::accel::{
    AccelError, Accelerator, build_accelerator, names_for, parse_accelerator, registry,
};
use crate::bvh::BuildParams;
use crate::measure::{self, PoolStart};
use crate::protocol::{self, RaySet};
use crate::ray::Ray;
use crate::scene::Scene;
use std::time::Duration;

/// Rows (accelerator × thread count) measured side by side by default,
/// taking their runs in turn: enough for a few volley kernels beside
/// obvhs's six presets on 1 and 2 threads, while a protocol mesh's
/// structures and hits for them take a few hundred MB.
pub const SIDE_BY_SIDE: usize = 24;

/// What a report measures.
#[derive(Clone, Debug)]
pub struct Plan<'a> {
    pub scenes: &'a [Scene],
    /// The protocol's ray sets to make for each scene.
    pub sets: &'a [RaySet],
    /// Ray files traced on every scene, with their names.
    pub files: &'a [(String, Vec<Ray>)],
    /// Accelerator names: empty for the report's default set, `["all"]`
    /// for every accelerator this build has.
    pub accels: &'a [String],
    /// Thread counts, one row per count.
    pub threads: &'a [usize],
    pub pool_start: PoolStart,
    pub ramp_up: Duration,
    /// Timed runs per row (the median is the score).
    pub runs: usize,
    /// Rows measured side by side ([`SIDE_BY_SIDE`] by default).
    pub side_by_side: usize,
}

/// Where a report run is, for a progress display.
#[derive(Clone, Copy, Debug)]
pub enum Progress<'a> {
    /// The reference hits of a scene's rays are being computed.
    Reference { scene: &'a str },
    /// A ray set asked for has no rays in this scene (bounce rays of a
    /// sphere scene; refracted rays where no primary ray hits a
    /// dielectric).
    NoRays { scene: &'a str, set: RaySet },
    /// A scene's measurements start: `rows` rows in all.
    Scene { scene: &'a str, rows: usize },
    /// A batch of accelerators is built and measured.
    Batch { scene: &'a str, names: &'a [String] },
    /// `rows` more rows are measured.
    Measured { rows: usize },
    /// The scene is done.
    SceneDone,
}

/// Why a report cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Accel(#[from] AccelError),
    #[error("--runs {0}: the protocol asks for at least 5 runs")]
    TooFewRuns(usize),
    #[error("--threads must be at least 1")]
    ZeroThreads,
    #[error("--side-by-side 0: at least one row must be measured at a time")]
    NothingSideBySide,
    /// A fault of the accelerator, not of the input: its two timed paths
    /// must give the same hits.
    #[error("{accel}: the kernel-only path's hits differ from the user path's on {scene} / {set}")]
    KernelDisagrees {
        accel: String,
        scene: String,
        set: String,
    },
}

/// The protocol image width when a ray list holds a whole protocol image
/// of coherent rays (so packets can trace tiles); else none.
pub fn image_width_of(rays: &[Ray]) -> Option<usize> {
    let w = protocol::WIDTH as usize;
    (rays.len() == w * protocol::HEIGHT as usize && looks_coherent(rays)).then_some(w)
}

/// Coherent when most rays share the first ray's origin (a pinhole camera's rays).
pub fn looks_coherent(rays: &[Ray]) -> bool {
    let Some(first) = rays.first() else {
        return true;
    };
    let same = rays.iter().filter(|r| r.origin == first.origin).count();
    same * 10 >= rays.len() * 9
}

impl Plan<'_> {
    /// Checks the plan before any long work: run and thread counts, and
    /// every named accelerator on every scene's primitive kind.
    pub fn validate(&self) -> Result<(), ReportError> {
        if self.runs < 5 {
            return Err(ReportError::TooFewRuns(self.runs));
        }
        if self.threads.contains(&0) {
            return Err(ReportError::ZeroThreads);
        }
        if self.side_by_side == 0 {
            return Err(ReportError::NothingSideBySide);
        }
        for scene in self.scenes {
            for a in self.accels.iter().filter(|a| *a != "all") {
                parse_accelerator(a, scene.kind())?;
            }
        }
        Ok(())
    }

    /// The accelerator names measured on `scene`: of the default set and of
    /// "all", those that can trace it (an instanced scene takes only
    /// two-level ones).
    fn names(&self, scene: &Scene) -> Vec<String> {
        match self.accels {
            [] => names_for(scene, registry().report_default(scene.kind())),
            [a] if a == "all" => names_for(scene, registry().names(scene.kind())),
            named => named.to_vec(),
        }
    }

    /// Measures every row of the plan and returns them, scene by scene and
    /// ray set by ray set.
    pub fn run(&self, mut progress: impl FnMut(Progress)) -> Result<Vec<Row>, ReportError> {
        self.validate()?;
        let mut rows = Vec::new();
        for scene in self.scenes {
            let names = self.names(scene);
            progress(Progress::Reference { scene: &scene.name });
            let reference = SceneReference::new(scene);
            let mut prepared = protocol_rays(scene, &reference, self.sets);
            for &set in self.sets {
                if !prepared.iter().any(|p| p.name == set.name()) {
                    progress(Progress::NoRays {
                        scene: &scene.name,
                        set,
                    });
                }
            }
            for (name, r) in self.files {
                prepared.push(PreparedRays {
                    name: name.clone(),
                    reference: reference.hits(r),
                    rays: r.clone(),
                    image_width: image_width_of(r),
                    camera: None,
                });
            }
            progress(Progress::Scene {
                scene: &scene.name,
                rows: names.len() * self.threads.len() * prepared.len(),
            });
            for batch in names.chunks((self.side_by_side / self.threads.len()).max(1)) {
                progress(Progress::Batch {
                    scene: &scene.name,
                    names: batch,
                });
                self.measure_batch(scene, batch, &prepared, &mut rows, &mut progress)?;
            }
            progress(Progress::SceneDone);
        }
        Ok(rows)
    }

    /// Builds the accelerators `batch` and measures them, each on every
    /// thread count, side by side on every ray set of `prepared`.
    fn measure_batch(
        &self,
        scene: &Scene,
        batch: &[String],
        prepared: &[PreparedRays],
        rows: &mut Vec<Row>,
        progress: &mut impl FnMut(Progress),
    ) -> Result<(), ReportError> {
        let built: Vec<Box<dyn Accelerator>> = batch
            .iter()
            .map(|name| build_accelerator(name, scene, BuildParams::default()))
            .collect::<Result<_, _>>()?;
        let contenders: Vec<measure::Contender> = built
            .iter()
            .flat_map(|a| {
                self.threads.iter().map(move |&t| measure::Contender {
                    accel: a.as_ref(),
                    threads: t,
                    pool_start: self.pool_start,
                    ramp_up: self.ramp_up,
                })
            })
            .collect();
        for set in prepared {
            let ms = measure::measure_with_camera(
                &contenders,
                &set.rays,
                &set.reference,
                self.runs,
                set.image_width,
                set.camera.as_ref(),
            );
            if let Some((c, _)) = contenders.iter().zip(&ms).find(|(_, m)| !m.kernel_agrees) {
                return Err(ReportError::KernelDisagrees {
                    accel: c.accel.name().to_string(),
                    scene: scene.name.clone(),
                    set: set.name.clone(),
                });
            }
            let scaling = measure::scaling_over_one_thread(&contenders, &ms);
            for ((c, m), scaling) in contenders.iter().zip(&ms).zip(scaling) {
                rows.push(
                    Row::new(&scene.name, &set.name, c.accel, c.threads, m)
                        .with_start(c.pool_start, c.ramp_up)
                        .with_scaling(scaling),
                );
            }
            progress(Progress::Measured {
                rows: contenders.len(),
            });
        }
        Ok(())
    }

    /// The lines under the report's tables that say what was measured and how.
    pub fn footnotes(&self) -> String {
        let mut out = format!(
            "isa {}; {}.\nMrays/s is the user's call (rays as held in, one hit per ray in ray order out), the median of {} runs; kernel: the same kernel from prepared SoA rays into SoA hit columns; camera: primary rays made in registers from the camera, hits in ray order. Errors are against the f64 watertight reference.\n",
            crate::isa(),
            crate::build_profile(),
            self.runs
        );
        let several = self.threads.iter().any(|&t| t > 1);
        match self.pool_start {
            PoolStart::Hot => {
                if !self.ramp_up.is_zero() {
                    out += &format!(
                        "Each tracing thread spins {} ms before a timed run starts its clock (--ramp-up-ms).\n",
                        self.ramp_up.as_millis()
                    );
                }
                if several {
                    out += "Rows on several threads are timed from the moment every worker runs (--pool-start hot).\n";
                }
            }
            PoolStart::Cold if several => {
                out += "Rows marked 2c, 4c, ... are timed from before the sleeping pool is woken (--pool-start cold).\n";
            }
            PoolStart::Cold => {}
        }
        if several && self.threads.contains(&1) {
            out += "vs 1t: throughput over the same accelerator's one-thread row, the median of the ratios of runs taken in the same round.\n";
        }
        out
    }
}
