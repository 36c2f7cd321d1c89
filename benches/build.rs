//! Build time of each volley builder against obvhs's presets, from the same
//! triangles (criterion `Throughput::Elements` in primitives).

mod common;

use common::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use volley::accel::spec::{AccelSpec, ObvhsPreset, ObvhsSpec, ObvhsTree};
use volley::bvh::{BuildParams, Builder, Bvh};
use volley::geometry::{Triangle, Watertight};

fn build(c: &mut Criterion) {
    for scene in bench_scenes() {
        let Some(tris) = scene.triangles() else {
            continue;
        };
        let mut group = c.benchmark_group(format!("build/{}", scene.name));
        group.throughput(Throughput::Elements(tris.len() as u64));
        group.sample_size(10);
        for builder in Builder::ALL {
            group.bench_function(
                BenchmarkId::from_parameter(format!("bvh2-{}", builder.name())),
                |b| {
                    b.iter(|| {
                        Bvh::<Triangle, Watertight>::build(
                            black_box(tris),
                            BuildParams::with_builder(builder),
                        )
                        .unwrap()
                    })
                },
            );
        }
        // obvhs through the report's adapter (includes converting the triangles).
        for &preset in ObvhsPreset::ALL {
            for &tree in ObvhsTree::ALL {
                let spec = ObvhsSpec { tree, preset };
                let name = AccelSpec::Obvhs(spec).to_string();
                group.bench_function(BenchmarkId::from_parameter(&name), |b| {
                    b.iter(|| volley::obvhs_compare::Obvhs::build(spec, black_box(tris)))
                });
            }
        }
        group.finish();
    }
}

criterion_group!(benches, build);
criterion_main!(benches);
