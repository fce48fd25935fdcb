//! The far medium (`render.far_medium`, docs/method.md §19) against the explicit
//! flakes it replaces, on a shipped scene: consecutive frames rendered by the volume
//! renderer without and with the medium, and optionally by the geometry reference
//! (every flake, `spp` samples). Prints per frame the flakes in view and the time
//! (placing + rendering, on the threads given), then the flakes' light (summed
//! luminance over the sky) of the medium render over the explicit one, their RMSE,
//! and each render's own frame-to-frame change (the flicker) over the frames.
//!
//! ```sh
//! cargo run --release --example far_medium -- configs/blizzard.toml 0 4 0 [K] [WIDTH] [KEY=VALUE ...]
//! ```
//!
//! Arguments: the config, the first frame, the frame count, the geometry
//! reference's spp (0: none), `render.far_medium_flakes` (default the config's), an
//! image width (the height scaled to keep the aspect; default the config's), and
//! `--set` overrides.

use std::path::Path;
use std::time::Instant;

use snowfall::metrics::{compare, flake_light, flicker, Shot};
use snowfall::{render_frame, Integrator, Scene};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let config = args.first().map_or("configs/blizzard.toml", |s| s.as_str());
    let arg = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (first, count, spp) = (arg(1, 0.0) as u32, arg(2, 4.0) as u32, arg(3, 0.0) as u32);
    // Any further arguments are `--set` overrides, KEY=VALUE.
    let sets: Vec<String> = args.iter().skip(6).cloned().collect();
    let mut base = snowfall::config::load_with(Path::new(config), &sets).expect("a valid config");
    if let Some(k) = args.get(4).and_then(|s| s.parse().ok()) {
        base.render.far_medium_flakes = k;
    }
    if let Some(w) = args.get(5).and_then(|s| s.parse::<u32>().ok()) {
        let h = (w as f64 * base.output.height as f64 / base.output.width as f64).round();
        base.output.width = w;
        base.output.height = (h as u32).max(1);
    }
    // SNOWFALL_STRIDE=S takes every S-th frame (independent flakes and turns).
    let stride: u32 = std::env::var("SNOWFALL_STRIDE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let frames: Vec<u32> = (0..count).map(|i| first + i * stride).collect();
    let mut empty = base.clone();
    empty.snow.density = 0.0;
    empty.snow.count = Some(0);
    let sky_scene = Scene::new(&empty).expect("sky");
    let sky = render_frame(&sky_scene, &sky_scene.prepare_frame(0), Integrator::Volume);
    let render = |medium: bool, geometry: bool| {
        let mut desc = base.clone();
        desc.render.far_medium = medium;
        if geometry {
            desc.render.renderer = snowfall::config::Renderer::Geometry;
            desc.render.spp = spp;
        }
        let start = Instant::now();
        let scene = Scene::new(&desc).expect("scene");
        let setup = start.elapsed().as_secs_f64();
        if let Some(m) = &scene.medium {
            println!(
                "medium: from {:.2} m (flakes gone past {:.2} m), sigma {:.3e} /m, {:.3} s to build the scene",
                m.start, m.full, m.sigma, setup
            );
        }
        let integrator = Integrator::for_scene(&desc);
        let films: Vec<Vec<glam::Vec3>> = frames
            .iter()
            .map(|&k| {
                let start = Instant::now();
                let f = scene.prepare_frame(k);
                let film = render_frame(&scene, &f, integrator);
                println!(
                    "  {} frame {k}: {} in view, {:.2} s",
                    if geometry {
                        "geometry"
                    } else if medium {
                        "medium"
                    } else {
                        "explicit"
                    },
                    f.flakes_in_view(),
                    start.elapsed().as_secs_f64()
                );
                film.pixels
            })
            .collect();
        films
    };
    let explicit = render(false, false);
    let medium = render(true, false);
    let width = base.output.width as usize;
    let exposure = base.output.exposure;
    let report = |name: &str, image: &[Vec<glam::Vec3>], reference: &[Vec<glam::Vec3>]| {
        let (mut light, mut reference_light, mut rmse) = (0.0, 0.0, 0.0);
        for (a, b) in image.iter().zip(reference) {
            let s = |p| Shot {
                pixels: p,
                background: &sky.pixels,
                width,
            };
            light += flake_light(s(a), exposure);
            reference_light += flake_light(s(b), exposure);
            rmse += compare(s(a), s(b), exposure).rmse;
        }
        let a: Vec<&[glam::Vec3]> = image.iter().map(|f| f.as_slice()).collect();
        let b: Vec<&[glam::Vec3]> = reference.iter().map(|f| f.as_slice()).collect();
        let change = flicker(&a, &b, exposure);
        println!(
            "{name}: light ratio {:.4}, rmse {:.5}, change {:.5} vs {:.5} (ratio {:.3})",
            light / reference_light,
            rmse / image.len() as f64,
            change.map_or(0.0, |c| c.change),
            change.map_or(0.0, |c| c.reference_change),
            change.map_or(1.0, |c| c.flicker_ratio),
        );
    };
    report("medium vs explicit", &medium, &explicit);
    if spp > 0 {
        let geometry = render(false, true);
        report("explicit vs geometry", &explicit, &geometry);
        report("medium vs geometry", &medium, &geometry);
    }
}
