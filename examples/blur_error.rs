//! The cost and the error of motion blur and depth of field on a shipped scene:
//! one frame rendered still, with a 180 degree shutter, and with the shutter and a
//! lens, by the volume renderer (its time on the threads it is given) and by the
//! geometry reference with the same shutter and lens, time and lens sampled per
//! sample (docs/method.md §18). Prints, per setting, the volume frame's time over
//! the still frame's and its flake RMSE against that setting's reference (with the
//! reference's own noise: a second reference of other sample streams against the
//! first).
//!
//! ```sh
//! cargo run --release --example blur_error -- configs/quickstart.toml 0 256
//! ```

use std::path::Path;
use std::time::Instant;

use snowfall::metrics::{compare, Shot};
use snowfall::render::render_frame_stream;
use snowfall::{load_config, render_frame, Integrator, Scene};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let config = args
        .first()
        .map_or("configs/quickstart.toml", |s| s.as_str());
    let frame: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let spp: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(256);
    let base = load_config(Path::new(config)).expect("a valid config");
    let mut still_time = None;
    println!("setting | volume time | over still | rmse_flake | reference noise | light ratio");
    for (name, shutter, aperture) in [
        ("still", 0.0, 0.0),
        ("shutter 0.5", 0.5, 0.0),
        ("shutter 0.5, f/2.8", 0.5, 2.8),
    ] {
        let mut desc = base.clone();
        desc.camera.shutter = shutter;
        desc.camera.aperture_f = aperture;
        let scene = Scene::new(&desc).expect("scene");
        let f = scene.prepare_frame(frame);
        let start = Instant::now();
        let image = render_frame(&scene, &f, Integrator::Volume);
        let took = start.elapsed().as_secs_f64();
        let still = *still_time.get_or_insert(took);
        let mut empty = desc.clone();
        empty.snow.density = 0.0;
        empty.snow.count = Some(0);
        let sky_scene = Scene::new(&empty).expect("sky");
        let sky = render_frame(
            &sky_scene,
            &sky_scene.prepare_frame(frame),
            Integrator::Volume,
        );
        let mut gdesc = desc.clone();
        gdesc.render.renderer = snowfall::config::Renderer::Geometry;
        gdesc.render.spp = spp;
        let gscene = Scene::new(&gdesc).expect("geometry scene");
        let gframe = gscene.prepare_frame(frame);
        let integrator = Integrator::for_scene(&gdesc);
        let reference = render_frame(&gscene, &gframe, integrator);
        let (second, _) = render_frame_stream(&gscene, &gframe, integrator, 1, false);
        let width = image.width as usize;
        let shot = |pixels| Shot {
            pixels,
            background: &sky.pixels,
            width,
        };
        let exposure = desc.output.exposure;
        let m = compare(shot(&image.pixels), shot(&reference.pixels), exposure);
        let noise = compare(shot(&second.pixels), shot(&reference.pixels), exposure);
        println!(
            "{name} | {took:.2} s | {:.2}x | {:.5} | {:.5} | {:.4}",
            took / still,
            m.rmse_flake,
            noise.rmse_flake,
            m.light_ratio
        );
    }
}
