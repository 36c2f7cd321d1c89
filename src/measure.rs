//! Measuring an accelerator on a ray set: throughput over repeated runs and
//! error against the reference (PROTOCOL.md, "Scores").
//!
//! Only tracing is timed: no build, no file I/O, no reference, and not the
//! one-time transpose of the rays into the SoA form packet kernels read
//! (made once per ray set, as a packet API receives SoA input), nor the
//! transpose of the SoA hit columns every accelerator writes into
//! ([`crate::hits`]; a packet API's output form) back to one hit per ray for
//! scoring. Each run
//! traces every ray once; the median of the runs is the score, min and max
//! are reported beside it. With more than one thread the rays are split into
//! fixed chunks over a rayon pool of exactly that many threads, so the hits
//! do not depend on the thread count. Several accelerators (or thread counts)
//! measured together take their runs in turn ([`measure_side_by_side`]).

use crate::accel::Accelerator;
use crate::hits::HitSoA;
use crate::packet::{RaySoA, RayStream};
use crate::ray::{Hit, Ray};
use crate::reference::{RefHit, RefPrimitive, Reference};
use crate::score::ErrorStats;
use rayon::prelude::*;
use std::time::Instant;

/// Rays per parallel work item: large enough to amortize scheduling, small
/// enough to balance two threads.
pub const CHUNK: usize = 4096;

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
}

/// A measured accelerator on one ray set.
#[derive(Clone, Debug)]
pub struct Measurement {
    pub throughput: Throughput,
    pub errors: ErrorStats,
    pub hits: Vec<Option<Hit>>,
}

/// One accelerator at one thread count, measured beside others by
/// [`measure_side_by_side`].
#[derive(Clone, Copy)]
pub struct Contender<'a> {
    pub accel: &'a dyn Accelerator,
    pub threads: usize,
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
    let one = [Contender { accel, threads }];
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
    // The SoA form is made once, untimed, like loading the ray file.
    let soa = RaySoA::new(rays, image_width);
    let stream = RayStream::new(rays, &soa);
    // Hits are traced into SoA columns, the output form of a packet API
    // (`crate::hits`), and turned into one `Option<Hit>` per ray for scoring
    // after the timed runs, as the rays were turned into SoA form before.
    let mut hits: Vec<HitSoA> = contenders.iter().map(|_| HitSoA::new(rays.len())).collect();
    let mut mrays = vec![Vec::with_capacity(runs.max(1)); contenders.len()];
    for _ in 0..runs.max(1) {
        for (k, c) in contenders.iter().enumerate() {
            let mut out = hits[k].columns();
            let start = Instant::now();
            match pools.get(&c.threads) {
                None => c.accel.trace_stream_soa(&stream, image_width, &mut out),
                Some(pool) => {
                    pool.install(|| c.accel.trace_parallel_soa(&stream, out, CHUNK, image_width))
                }
            }
            let secs = start.elapsed().as_secs_f64();
            mrays[k].push(rays.len() as f64 / secs.max(1e-12) / 1e6);
        }
    }
    hits.into_iter()
        .zip(mrays)
        .map(|(soa, runs)| {
            let hits = soa.to_hits(&stream);
            Measurement {
                throughput: Throughput { runs },
                errors: ErrorStats::compare(&hits, reference),
                hits,
            }
        })
        .collect()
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
}
