//! `cargo bench`: voxelizing one flake at 32^3, the per-frame BVH over 100,000 flake
//! bounds (rebuild, and obvhs' refit for comparison), and one quickstart frame at 1
//! and 2 threads.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use rand::{Rng, SeedableRng};

use snowfall::accel::FlakeBvh;
use snowfall::config;
use snowfall::flake::generate_prototype;
use snowfall::integrator::Integrator;
use snowfall::math::Bounds;
use snowfall::render::render_frame;
use snowfall::scene::{PrepareTimes, Scene};
use snowfall::texture::{voxelize, GridFrame};

fn voxelization(c: &mut Criterion) {
    let desc = config::parse("", Path::new("bench.toml")).expect("default scene");
    // Prototype 0 of the default scene and an aggregate, at 32^3.
    let mut g = c.benchmark_group("voxelize");
    for index in 0..3u32 {
        let proto = generate_prototype(&desc.snow, desc.seed, index);
        let frame = GridFrame::for_mesh(&proto.mesh, 32);
        let name = format!("{:?}_{}polys_32", proto.kind, proto.mesh.polygons.len());
        g.bench_function(name, |b| b.iter(|| voxelize(&proto.mesh, frame)));
    }
    g.finish();
}

fn bvh(c: &mut Criterion) {
    let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(1);
    let bounds: Vec<Bounds> = (0..100_000)
        .map(|_| {
            let p = Vec3::new(
                r.random_range(-5.0..5.0),
                r.random_range(-3.0..3.0),
                r.random_range(0.0..10.0),
            );
            Bounds::new(p - Vec3::splat(0.004), p + Vec3::splat(0.004))
        })
        .collect();
    let mut g = c.benchmark_group("bvh_100k");
    let mut bvh = FlakeBvh::new();
    g.bench_function("rebuild", |b| b.iter(|| bvh.build(&bounds)));
    let moved: Vec<Bounds> = bounds
        .iter()
        .map(|b| Bounds::new(b.min - Vec3::Y * 0.04, b.max - Vec3::Y * 0.04))
        .collect();
    bvh.build(&bounds);
    g.bench_function("refit", |b| b.iter(|| bvh.refit(&moved)));
    g.finish();
}

fn quickstart_frame(c: &mut Criterion) {
    let desc = config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
    let scene = Scene::new(&desc).unwrap();
    let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
    let integrator = Integrator::for_scene(&desc);
    let mut g = c.benchmark_group("quickstart_frame0");
    g.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        g.bench_function(format!("render_{threads}_threads"), |b| {
            b.iter(|| pool.install(|| render_frame(&scene, &frame, integrator)))
        });
    }
    g.bench_function("prepare", |b| {
        let mut bvh = Some(FlakeBvh::new());
        b.iter(|| {
            let f = scene.prepare(
                1,
                bvh.take().unwrap_or_default(),
                &mut PrepareTimes::default(),
            );
            bvh = Some(f.bvh);
        })
    });
    g.finish();
}

/// Refit against rebuild, judged by what the frame pays: the quickstart's frame-0
/// flakes moved on by `frames` frames, their BVH refitted from frame 0 or rebuilt,
/// then every primary ray of the frame traversed.
fn bvh_refit_or_rebuild(c: &mut Criterion) {
    let desc = config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
    let scene = Scene::new(&desc).expect("scene");
    let first = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
    let mut g = c.benchmark_group("bvh_after_motion");
    g.sample_size(10);
    for frames in [1u32, 24] {
        let t = scene.time(frames);
        let moved: Vec<Bounds> = first
            .instances
            .iter()
            .map(|i| {
                let flake = &scene.flakes[i.flake as usize];
                let rel = scene.relative_position(&flake.path, t);
                let rotation = scene.fall.rotation(&flake.path, t);
                scene
                    .instance(i.flake, i.prototype, rel, rotation, i.level, i.blow_up)
                    .bounds
            })
            .collect();
        let original: Vec<Bounds> = first.instances.iter().map(|i| i.bounds).collect();
        let mut refitted = FlakeBvh::new();
        refitted.build(&original);
        refitted.refit(&moved);
        let mut rebuilt = FlakeBvh::new();
        rebuilt.build(&moved);
        let traverse = |bvh: &FlakeBvh| {
            let mut n = 0u64;
            for y in 0..scene.camera.height {
                for x in 0..scene.camera.width {
                    let ray = scene.camera.ray(x as f32 + 0.5, y as f32 + 0.5);
                    bvh.candidates(&ray, f32::INFINITY, |_| n += 1);
                }
            }
            n
        };
        g.bench_function(format!("refit_then_traverse_{frames}_frames"), |b| {
            b.iter(|| {
                refitted.refit(&moved);
                traverse(&refitted)
            })
        });
        g.bench_function(format!("rebuild_then_traverse_{frames}_frames"), |b| {
            b.iter(|| {
                rebuilt.build(&moved);
                traverse(&rebuilt)
            })
        });
        eprintln!(
            "after {frames} frame(s): candidates per frame refitted {} rebuilt {}",
            traverse(&refitted),
            traverse(&rebuilt)
        );
    }
    g.finish();
}

criterion_group!(
    benches,
    voxelization,
    bvh,
    bvh_refit_or_rebuild,
    quickstart_frame
);
criterion_main!(benches);
