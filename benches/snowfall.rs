//! `cargo bench`: voxelizing one flake at 32^3, building one level by each texture
//! method and orientation count (bytes printed beside), the per-frame BVH over 100,000
//! flake bounds (rebuild, and obvhs' refit for comparison), one quickstart frame at 1
//! and 2 threads, one quickstart frame by each method, and one quickstart frame at
//! three widths of the level blend, and the phases of a heavy-snow frame with 100,000
//! flakes in view (placing and BVH, splat binning, rendering).

use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use rand::{Rng, SeedableRng};

use snowfall::accel::FlakeBvh;
use snowfall::config;
use snowfall::config::Method;
use snowfall::flake::generate_prototype;
use snowfall::integrator::Integrator;
use snowfall::math::Bounds;
use snowfall::render::render_frame;
use snowfall::scene::{PrepareTimes, Scene};
use snowfall::texture::basic::{BasicLevel, SphereDirs};
use snowfall::texture::improved::ImprovedLevel;
use snowfall::texture::isotropic::IsoLevel;
use snowfall::texture::{voxelize, voxelize_with, GridFrame, Texture};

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

/// One level of each method for one aggregate flake, straight from its polygons (the
/// isotropic method's voxelization included), at 32^3 (level 0) and 8^3 (level 2);
/// the basic type's direction sets, made once per count and shared, timed apart.
fn texture_build(c: &mut Criterion) {
    let desc = config::parse("", Path::new("bench.toml")).expect("default scene");
    let proto = generate_prototype(&desc.snow, desc.seed, 2);
    let frame = GridFrame::for_mesh(&proto.mesh, 32);
    let mut g = c.benchmark_group("texture_build");
    g.sample_size(20);
    let counts = [6usize, 24, 96, 384, 1536];
    let dirs: Vec<Arc<SphereDirs>> = counts
        .iter()
        .map(|&n| Arc::new(SphereDirs::new(n)))
        .collect();
    for level in [0u32, 2] {
        let res = 32 >> level;
        let mut texture = desc.texture.clone();
        texture.resolution = 32;
        let iso = || {
            let vox = voxelize_with(&proto.mesh, &proto.materials, frame);
            Texture::Isotropic(IsoLevel::build(&vox, level))
        };
        let improved = || {
            Texture::Improved(ImprovedLevel::build(
                &proto,
                frame,
                level,
                &texture,
                &desc.shading,
            ))
        };
        eprintln!("isotropic {res}^3: {} bytes", iso().bytes());
        eprintln!("improved {res}^3: {} bytes", improved().bytes());
        g.bench_function(format!("isotropic_{res}cubed"), |b| b.iter(iso));
        g.bench_function(format!("improved_{res}cubed"), |b| b.iter(improved));
        for (n, d) in counts.iter().zip(&dirs) {
            let basic = || {
                Texture::Basic(BasicLevel::build(
                    &proto,
                    frame,
                    level,
                    d.clone(),
                    &texture,
                    &desc.shading,
                ))
            };
            eprintln!("basic {n} {res}^3: {} bytes", basic().bytes());
            g.bench_function(format!("basic_{n}_{res}cubed"), |b| b.iter(basic));
        }
    }
    for n in counts {
        g.bench_function(format!("direction_set_{n}"), |b| {
            b.iter(|| SphereDirs::new(n))
        });
    }
    g.finish();
}

/// Quickstart frame 0 at 2 threads by each method (textures built beforehand).
fn method_frame(c: &mut Criterion) {
    let mut g = c.benchmark_group("quickstart_frame0_by_method");
    g.sample_size(10);
    for method in [Method::Isotropic, Method::Basic, Method::Improved] {
        let mut desc =
            config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
        desc.texture.method = method;
        let scene = Scene::new(&desc).expect("scene");
        let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
        let integrator = Integrator::for_scene(&desc);
        eprintln!(
            "{}: textures for frame 0 hold {} bytes",
            config::method_name(method),
            scene.cache.bytes()
        );
        g.bench_function(config::method_name(method), |b| {
            b.iter(|| render_frame(&scene, &frame, integrator))
        });
    }
    g.finish();
}

/// Quickstart frame 0 at 2 threads with `texture.lod_blend` 0, 0.5 and 1 (textures
/// built beforehand): what drawing blended flakes as two instances costs.
fn lod_blend(c: &mut Criterion) {
    let mut g = c.benchmark_group("lod_blend");
    g.sample_size(10);
    for blend in [0.0f32, 0.5, 1.0] {
        let mut desc =
            config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
        desc.texture.lod_blend = blend;
        let scene = Scene::new(&desc).expect("scene");
        let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
        let integrator = Integrator::for_scene(&desc);
        eprintln!(
            "lod_blend {blend}: {} flakes in view as {} instances, {} textures",
            frame.flakes_in_view(),
            frame.instances.len(),
            scene.cache.records().len()
        );
        g.bench_function(format!("quickstart_frame0_blend_{blend}"), |b| {
            b.iter(|| render_frame(&scene, &frame, integrator))
        });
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

/// The phases of one frame of `configs/blizzard.toml` at 640 x 360 with about
/// 100,000 flakes in view (density 14.6, a tenth of the blizzard's): placing the
/// flakes (cells, fall paths, levels, instances, BVH), binning the splats, and
/// rendering (on the binned frame).
fn heavy_snow(c: &mut Criterion) {
    let mut desc = config::load(Path::new("configs/blizzard.toml")).expect("blizzard config");
    desc.output.width = 640;
    desc.output.height = 360;
    desc.snow.density = 14.6;
    // The explicit flakes, every one (the far medium would take those past 35 m).
    desc.render.far_medium = false;
    let scene = Scene::new(&desc).unwrap();
    let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
    let integrator = Integrator::for_scene(&desc);
    let mut g = c.benchmark_group("heavy_snow_100k");
    g.sample_size(10);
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
    g.bench_function("bin_splats", |b| {
        b.iter_batched(
            || scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default()),
            |f| {
                snowfall::integrator::volume::splats(&scene, &f);
                f
            },
            criterion::BatchSize::PerIteration,
        )
    });
    snowfall::integrator::volume::splats(&scene, &frame);
    g.bench_function("render_2_threads", |b| {
        b.iter(|| render_frame(&scene, &frame, integrator))
    });
    g.finish();
}

/// A whole frame (placing and rendering, 2 threads) of `configs/blizzard.toml` at
/// 640 x 360, 938,000 flakes in view, with its far medium (docs/method.md §19) and
/// with every flake explicit: the medium's speed-up, as a ratio of one run.
fn blizzard_far_medium(c: &mut Criterion) {
    let mut g = c.benchmark_group("blizzard_640_far_medium");
    g.sample_size(10);
    for medium in [true, false] {
        let mut desc = config::load(Path::new("configs/blizzard.toml")).expect("blizzard config");
        desc.output.width = 640;
        desc.output.height = 360;
        desc.render.far_medium = medium;
        let scene = Scene::new(&desc).unwrap();
        let integrator = Integrator::for_scene(&desc);
        let name = if medium {
            "frame_medium"
        } else {
            "frame_explicit"
        };
        g.bench_function(name, |b| {
            let mut bvh = Some(FlakeBvh::new());
            b.iter(|| {
                let f = scene.prepare(
                    12,
                    bvh.take().unwrap_or_default(),
                    &mut PrepareTimes::default(),
                );
                let film = render_frame(&scene, &f, integrator);
                bvh = Some(f.bvh);
                film
            })
        });
    }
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
                let flake = scene.flake(i.flake);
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

/// The geometry renderer's camera rays per second on quickstart frame 0 (triangle
/// BVHs built beforehand), at 1 and 2 threads and at 1 and 16 samples per pixel;
/// then, in the same run, the texture renderer (improved, 1 ray per pixel) on the
/// same frame, for the time ratio of the equal-error comparison (the errors come from
/// `snowfall study configs/study.toml`).
fn geometry_rays(c: &mut Criterion) {
    let base = config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
    let mut g = c.benchmark_group("geometry_rays");
    g.sample_size(10);
    let pixels = (base.output.width * base.output.height) as u64;
    for spp in [1u32, 16] {
        let mut desc = base.clone();
        desc.render.renderer = config::Renderer::Geometry;
        desc.render.spp = spp;
        let scene = Scene::new(&desc).expect("scene");
        let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
        for i in &frame.instances {
            scene.geometry(i.prototype);
        }
        let integrator = Integrator::for_scene(&desc);
        g.throughput(criterion::Throughput::Elements(pixels * spp as u64));
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool");
            g.bench_function(format!("spp{spp}_{threads}_threads"), |b| {
                b.iter(|| pool.install(|| render_frame(&scene, &frame, integrator)))
            });
        }
    }
    let mut desc = base.clone();
    desc.texture.method = Method::Improved;
    let scene = Scene::new(&desc).expect("scene");
    let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
    let integrator = Integrator::for_scene(&desc);
    g.throughput(criterion::Throughput::Elements(pixels));
    g.bench_function("improved_texture_2_threads", |b| {
        b.iter(|| render_frame(&scene, &frame, integrator))
    });
    g.finish();
}

/// Motion blur and depth of field (docs/method.md §18): quickstart frame 0 on 2
/// threads without blur, with a 180 degree shutter, and with the shutter and a
/// 50 mm lens at f/2.8 focused on the target; the goal is at most twice the time
/// of the still frame.
fn blur(c: &mut Criterion) {
    let mut g = c.benchmark_group("quickstart_frame0_blur");
    g.sample_size(10);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    for (name, shutter, aperture) in [
        ("still", 0.0, 0.0),
        ("shutter_0.5", 0.5, 0.0),
        ("shutter_0.5_f2.8", 0.5, 2.8),
    ] {
        let mut desc =
            config::load(Path::new("configs/quickstart.toml")).expect("quickstart config");
        desc.camera.shutter = shutter;
        desc.camera.aperture_f = aperture;
        let scene = Scene::new(&desc).unwrap();
        let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
        let integrator = Integrator::for_scene(&desc);
        g.bench_function(name, |b| {
            b.iter(|| pool.install(|| render_frame(&scene, &frame, integrator)))
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    blur,
    geometry_rays,
    voxelization,
    texture_build,
    method_frame,
    lod_blend,
    bvh,
    bvh_refit_or_rebuild,
    quickstart_frame,
    heavy_snow,
    blizzard_far_medium
);
criterion_main!(benches);
