//! Measuring an accelerator on a ray set: throughput over repeated runs and
//! error against the reference (PROTOCOL.md, "Scores").
//!
//! Only tracing is timed: no build, no file I/O, no reference. The headline
//! figure ([`Measurement::throughput`]) is the call a user makes: the rays as
//! the caller holds them (`&[Ray]`, in ray order) in, one `Option<Hit>` per
//! ray in ray order out, every conversion between those layouts and the
//! kernels' inside the clock ([`Accelerator::trace`], or
//! [`Accelerator::trace_image`] for an image). Beside it, for accelerators
//! with a kernel of their own for SoA input ([`Accelerator::has_soa_kernel`]),
//! the kernel-only figure ([`Measurement::kernel`]): rays transposed into
//! SoA form once, before the clock, and hits left in SoA columns
//! ([`crate::hits`]), as a packet API that receives and returns SoA does.
//! Each run
//! traces every ray once; the median of the runs is the score, min and max
//! are reported beside it. With more than one thread the rays are split into
//! fixed work items (image bands or ray chunks) over a rayon pool of exactly
//! that many threads, so the hits do not depend on the thread count, and the
//! clock starts as [`PoolStart`] says: by default once every worker is
//! running, so that waking sleeping workers is not timed as tracing. Each
//! timed thread first runs for a short ramp-up ([`RAMP_UP`]), so it is at
//! speed when the clock starts, as a renderer's threads are ([`PoolStart::Cold`]
//! times every run, one thread or several, as a caller meets it: no
//! ramp-up). Several
//! accelerators (or thread counts) measured together take their runs in turn
//! ([`measure_side_by_side`]).

use crate::accel::{Accelerator, parallel_step};
use crate::hits::HitSoA;
use crate::packet::IMAGE_BAND_ROWS;
use crate::packet::{RaySoA, RayStream};
use crate::ray::{Hit, Ray};
use crate::reference::{RefHit, RefPrimitive, Reference};
use crate::scene::CameraBasis;
use crate::score::ErrorStats;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Rays per parallel work item: large enough to amortize scheduling, small
/// enough to balance two threads.
pub const CHUNK: usize = 4096;

/// How long every thread that traces a timed run spins before the clock
/// starts (see [`Contender::ramp_up`]), unless a pool starts cold.
///
/// On a shared virtual machine a vCPU that sat idle, while other contenders
/// took their turn, can run slower for a while after it wakes, and a
/// two-thread packet run lasts only ten or so milliseconds. Out of tree, a
/// packet kernel's two-thread runs taken in turn with another
/// accelerator's gained clearly less over one thread than the same runs
/// alone; a few milliseconds of work on both cores before the clock brought
/// the gain back in A/B pairs, half a millisecond did not (papers.md, "Two
/// threads: ramp-up and paired ratios"). Spinning every timed thread first
/// measures one and several threads alike at the speed of a renderer's
/// threads, which trace frame after frame.
pub const RAMP_UP: Duration = Duration::from_millis(5);

/// Throughput of repeated runs, in Mrays/s.
#[derive(Clone, Debug, PartialEq)]
pub struct Throughput {
    pub runs: Vec<f64>,
}

impl Throughput {
    pub fn median(&self) -> f64 {
        let mut v = self.runs.clone();
        v.sort_by(f64::total_cmp);
        match v.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => v[n / 2],
            n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        }
    }
    pub fn min(&self) -> f64 {
        self.runs.iter().copied().fold(f64::INFINITY, f64::min)
    }
    pub fn max(&self) -> f64 {
        self.runs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    /// The median over runs of this run's throughput over `base`'s run of
    /// the same index: for contenders measured side by side
    /// ([`measure_side_by_side`]), runs of one index were taken in the same
    /// round, so a slow spell of the machine that spans a round divides
    /// out. NaN without paired runs.
    pub fn median_ratio_to(&self, base: &Throughput) -> f64 {
        debug_assert!(
            base.runs.is_empty() || self.runs.len() == base.runs.len(),
            "runs of contenders measured side by side"
        );
        let ratios = self
            .runs
            .iter()
            .zip(&base.runs)
            .map(|(a, b)| a / b)
            .collect();
        Throughput { runs: ratios }.median()
    }
}

/// A measured accelerator on one ray set.
#[derive(Clone, Debug)]
pub struct Measurement {
    /// The user's call: `&[Ray]` in, `Option<Hit>` per ray out.
    pub throughput: Throughput,
    /// Kernel only: prepared SoA rays in, SoA hit columns out (`None` for an
    /// accelerator without a SoA kernel of its own, whose two paths are one).
    pub kernel: Option<Throughput>,
    /// Errors of the user path's hits against the reference.
    pub errors: ErrorStats,
    /// The user path's hits, in ray order.
    pub hits: Vec<Option<Hit>>,
    /// Camera rays made in registers ([`Accelerator::trace_camera`]), for
    /// primary rays whose camera is given and accelerators with a kernel of
    /// their own ([`Accelerator::has_soa_kernel`]); else `None`.
    pub camera: Option<Throughput>,
    /// Whether the kernel-only and camera paths gave the user path's hits,
    /// bit for bit (always `true` without them).
    pub kernel_agrees: bool,
}

/// When a run on more than one thread starts its clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PoolStart {
    /// Once every worker of the pool is running: the workers meet at a
    /// spinning barrier, the last to arrive starts the clock (after the
    /// contender's ramp-up, [`RAMP_UP`] by default), and they then
    /// take work items from a shared counter until none are left; the clock
    /// stops when the last worker finishes. This is a renderer's steady state,
    /// whose workers are busy from one frame to the next. Between runs rayon's
    /// workers fall asleep, and on a virtual machine waking a sleeping vCPU
    /// can take milliseconds, a large share of a run that lasts tens of them
    /// (`volley report --pool-start cold` shows it).
    #[default]
    Hot,
    /// Before the work is handed to the sleeping pool
    /// ([`rayon::ThreadPool::install`] of
    /// [`Accelerator::trace_parallel_soa`]): the time to wake the workers is
    /// timed too. No run, on one thread or several, takes a ramp-up.
    Cold,
}

impl PoolStart {
    /// The stable name, as `--pool-start` takes it and JSON rows give it.
    pub fn name(self) -> &'static str {
        match self {
            PoolStart::Hot => "hot",
            PoolStart::Cold => "cold",
        }
    }
}

/// One accelerator at one thread count, measured beside others by
/// [`measure_side_by_side`].
#[derive(Clone, Copy)]
pub struct Contender<'a> {
    pub accel: &'a dyn Accelerator,
    pub threads: usize,
    /// How runs on more than one thread start their clock; for one thread,
    /// only whether the ramp-up applies (not when cold).
    pub pool_start: PoolStart,
    /// How long each tracing thread spins before the clock starts: the
    /// calling thread of a one-thread run, every worker of a hot pool
    /// ([`RAMP_UP`] by default). Ignored by [`PoolStart::Cold`], which times
    /// the pool as a caller meets it.
    pub ramp_up: Duration,
}

/// Traces `rays` `runs` times on `threads` threads (1: the calling thread
/// alone, no pool), timing each run, and scores the last run's hits.
/// `image_width`: the rays are a row-major image of that width (primary
/// rays), which packet accelerators trace in tiles.
pub fn measure(
    accel: &dyn Accelerator,
    rays: &[Ray],
    reference: &[Option<RefHit>],
    runs: usize,
    threads: usize,
    image_width: Option<usize>,
) -> Measurement {
    let one = [Contender {
        accel,
        threads,
        pool_start: PoolStart::Hot,
        ramp_up: RAMP_UP,
    }];
    measure_side_by_side(&one, rays, reference, runs, image_width)
        .pop()
        .expect("one measurement per contender")
}

/// [`measure`] for several contenders at once, round-robin: run `r` of every
/// contender is timed before run `r + 1` of any, so a shared machine's slow
/// spells fall on all of them alike and their ratios hold better than
/// those of rows measured one after another. One measurement per contender,
/// in order.
pub fn measure_side_by_side(
    contenders: &[Contender<'_>],
    rays: &[Ray],
    reference: &[Option<RefHit>],
    runs: usize,
    image_width: Option<usize>,
) -> Vec<Measurement> {
    measure_with_camera(contenders, rays, reference, runs, image_width, None)
}

/// [`measure_side_by_side`] for an image of primary rays made by `camera`
/// (`rays` are [`CameraBasis::rays`]), which also times tracing the camera's
/// rays made in registers ([`Measurement::camera`]).
pub fn measure_with_camera(
    contenders: &[Contender<'_>],
    rays: &[Ray],
    reference: &[Option<RefHit>],
    runs: usize,
    image_width: Option<usize>,
    camera: Option<&CameraBasis>,
) -> Vec<Measurement> {
    let camera = camera.filter(|c| {
        image_width == Some(c.width as usize) && rays.len() == (c.width * c.height) as usize
    });
    // One pool per thread count above 1, shared by the contenders using it.
    let mut pools = std::collections::BTreeMap::new();
    for c in contenders.iter().filter(|c| c.threads > 1) {
        pools.entry(c.threads).or_insert_with(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(c.threads)
                .build()
                .expect("thread pool")
        });
    }
    // For the kernel-only figure the SoA form is made once, untimed.
    let soa = RaySoA::new(rays, image_width);
    let stream = RayStream::new(rays, &soa);
    let user_stream = RayStream::of_rays(rays);
    let mut hits: Vec<Vec<Option<Hit>>> =
        contenders.iter().map(|_| vec![None; rays.len()]).collect();
    let mut kernel_hits: Vec<Option<HitSoA>> = contenders
        .iter()
        .map(|c| c.accel.has_soa_kernel().then(|| HitSoA::new(rays.len())))
        .collect();
    let mut camera_hits: Vec<Option<Vec<Option<Hit>>>> = contenders
        .iter()
        .map(|c| (camera.is_some() && c.accel.has_soa_kernel()).then(|| vec![None; rays.len()]))
        .collect();
    let mut user = vec![Vec::with_capacity(runs.max(1)); contenders.len()];
    let mut kernel = vec![Vec::with_capacity(runs.max(1)); contenders.len()];
    let mut made = vec![Vec::with_capacity(runs.max(1)); contenders.len()];
    let mrays = |secs: Duration| rays.len() as f64 / secs.as_secs_f64().max(1e-12) / 1e6;
    for _ in 0..runs.max(1) {
        for (k, c) in contenders.iter().enumerate() {
            let pool = pools.get(&c.threads);
            // The user's call: rays in their layout, hits in ray order.
            let out = &mut hits[k][..];
            let secs = match (pool, c.pool_start) {
                (None, pool_start) => {
                    if pool_start == PoolStart::Hot {
                        spin_until(Instant::now() + c.ramp_up);
                    }
                    let start = Instant::now();
                    match image_width {
                        Some(w) => c.accel.trace_image(rays, w, out),
                        None => c.accel.trace(rays, out),
                    }
                    start.elapsed()
                }
                (Some(pool), PoolStart::Cold) => {
                    let start = Instant::now();
                    pool.install(|| {
                        c.accel
                            .trace_parallel(&user_stream, out, CHUNK, image_width)
                    });
                    start.elapsed()
                }
                (Some(pool), PoolStart::Hot) => {
                    let (step, width) = parallel_step(&user_stream, CHUNK, image_width);
                    let items = out.chunks_mut(step).collect();
                    on_running_pool(pool, items, c.ramp_up, |i, h: &mut [Option<Hit>]| {
                        let first = i * step;
                        let part = user_stream.slice(first, first + h.len());
                        c.accel.trace_stream(&part, width, h)
                    })
                }
            };
            user[k].push(mrays(secs));
            // The kernel alone: prepared SoA rays, SoA hit columns.
            let Some(soa_hits) = &mut kernel_hits[k] else {
                continue;
            };
            let mut out = soa_hits.columns();
            let secs = match (pool, c.pool_start) {
                (None, pool_start) => {
                    if pool_start == PoolStart::Hot {
                        spin_until(Instant::now() + c.ramp_up);
                    }
                    let start = Instant::now();
                    c.accel.trace_stream_soa(&stream, image_width, &mut out);
                    start.elapsed()
                }
                (Some(pool), PoolStart::Cold) => {
                    let start = Instant::now();
                    pool.install(|| c.accel.trace_parallel_soa(&stream, out, CHUNK, image_width));
                    start.elapsed()
                }
                (Some(pool), PoolStart::Hot) => {
                    let (step, width) = parallel_step(&stream, CHUNK, image_width);
                    let (out, _) = out.split_at(stream.len());
                    on_running_pool(pool, out.chunks(step), c.ramp_up, |i, mut h| {
                        let first = i * step;
                        let part = stream.slice(first, first + h.len());
                        c.accel.trace_stream_soa(&part, width, &mut h)
                    })
                }
            };
            kernel[k].push(mrays(secs));
            // The camera's rays made in registers, never stored.
            let (Some(cam), Some(out)) = (camera, &mut camera_hits[k]) else {
                continue;
            };
            let secs = match (pool, c.pool_start) {
                (None, pool_start) => {
                    if pool_start == PoolStart::Hot {
                        spin_until(Instant::now() + c.ramp_up);
                    }
                    let start = Instant::now();
                    c.accel.trace_camera(cam, 0, out);
                    start.elapsed()
                }
                (Some(pool), PoolStart::Cold) => {
                    let start = Instant::now();
                    pool.install(|| c.accel.trace_camera_parallel(cam, out));
                    start.elapsed()
                }
                (Some(pool), PoolStart::Hot) => {
                    let band = cam.width as usize * IMAGE_BAND_ROWS;
                    let items = out.chunks_mut(band).collect();
                    on_running_pool(pool, items, c.ramp_up, |i, h: &mut [Option<Hit>]| {
                        c.accel.trace_camera(cam, (i * IMAGE_BAND_ROWS) as u32, h)
                    })
                }
            };
            made[k].push(mrays(secs));
        }
    }
    hits.into_iter()
        .zip(kernel_hits.into_iter().zip(camera_hits))
        .zip(user.into_iter().zip(kernel).zip(made))
        .map(|((hits, (soa, cam)), ((user, kernel), made))| {
            let kernel_agrees = soa.as_ref().is_none_or(|s| s.to_hits(&stream) == hits)
                && cam.as_ref().is_none_or(|c| *c == hits);
            Measurement {
                throughput: Throughput { runs: user },
                kernel: soa.map(|_| Throughput { runs: kernel }),
                camera: cam.map(|_| Throughput { runs: made }),
                errors: ErrorStats::compare(&hits, reference),
                hits,
                kernel_agrees,
            }
        })
        .collect()
}

/// For each contender on several threads, its throughput over that of the
/// same accelerator (the same object) on one thread among `contenders`, the median of
/// the per-round ratios ([`Throughput::median_ratio_to`]); `None` for one
/// thread or without such a contender. `measured` is
/// [`measure_side_by_side`]'s answer for `contenders`.
pub fn scaling_over_one_thread(
    contenders: &[Contender<'_>],
    measured: &[Measurement],
) -> Vec<Option<f64>> {
    let one_thread = |accel: &dyn Accelerator| {
        contenders
            .iter()
            .position(|c| c.threads == 1 && std::ptr::addr_eq(c.accel, accel))
    };
    contenders
        .iter()
        .zip(measured)
        .map(|(c, m)| {
            let base = one_thread(c.accel).filter(|_| c.threads > 1)?;
            Some(m.throughput.median_ratio_to(&measured[base].throughput))
        })
        .collect()
}

/// Spins until `deadline`.
fn spin_until(deadline: Instant) {
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Work items traced on `pool` by `work(index, item)`, timed from the
/// moment every worker is running, and has run for `ramp_up`, to the moment
/// the last one finishes ([`PoolStart::Hot`]). The work items are those of
/// [`Accelerator::trace_parallel`], so the hits are too; they are taken in
/// order from a shared counter, the dynamic schedule that balances threads
/// whatever each item costs.
fn on_running_pool<T: Send>(
    pool: &rayon::ThreadPool,
    items: Vec<T>,
    ramp_up: Duration,
    work: impl Fn(usize, T) + Sync,
) -> Duration {
    // Each item is taken out exactly once, by the worker that claims its
    // index; the locks are never contended.
    let items: Vec<Mutex<Option<T>>> = items.into_iter().map(|h| Mutex::new(Some(h))).collect();
    let next = AtomicUsize::new(0);
    let arrived = AtomicUsize::new(0);
    let start = OnceLock::new();
    let finished: Vec<Instant> = pool.broadcast(|ctx| {
        // The last to arrive sets the clock's start, `ramp_up` ahead.
        if arrived.fetch_add(1, Ordering::AcqRel) + 1 == ctx.num_threads() {
            let _ = start.set(Instant::now() + ramp_up);
        }
        let mut spins = 0u32;
        while start.get().is_none() {
            // Spin while the others wake; yield if they take long, so a pool
            // larger than the machine cannot starve the one still to come.
            spins += 1;
            if spins < 1 << 16 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        spin_until(*start.get().expect("set before the loop above ends"));
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else { break };
            let h = item
                .lock()
                .expect("no worker panicked holding an item")
                .take()
                .expect("each item is claimed once");
            work(i, h);
        }
        Instant::now()
    });
    let start = *start
        .get()
        .expect("the last worker to arrive set the clock's start");
    finished
        .into_iter()
        .map(|end| end.saturating_duration_since(start))
        .max()
        .unwrap_or_default()
}

/// Reference hits for a ray set, in parallel over the current rayon pool.
pub fn reference_hits<P: RefPrimitive>(
    reference: &Reference<P>,
    rays: &[Ray],
) -> Vec<Option<RefHit>> {
    rays.par_iter().map(|r| reference.closest_hit(r)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_min_max() {
        let t = Throughput {
            runs: vec![3.0, 1.0, 2.0, 10.0, 4.0],
        };
        assert_eq!((t.median(), t.min(), t.max()), (3.0, 1.0, 10.0));
        let t = Throughput {
            runs: vec![1.0, 2.0],
        };
        assert_eq!(t.median(), 1.5);
    }

    #[test]
    fn ratios_are_paired_by_round() {
        // Round by round the ratios are 50, 2 and 2: median 2. Pairing runs
        // by rank (20/1, 50/10, 200/100) or dividing the medians (50 / 10)
        // would give 5.
        let base = Throughput {
            runs: vec![1.0, 10.0, 100.0],
        };
        let two = Throughput {
            runs: vec![50.0, 20.0, 200.0],
        };
        assert_eq!(two.median_ratio_to(&base), 2.0);
        assert!(two.median_ratio_to(&Throughput { runs: vec![] }).is_nan());
    }
}
