//! What quantised texture storage (`[texture] storage = "quantized"`, docs/method.md
//! §17) costs in error and saves in bytes, per texture method, on the quickstart shot
//! and on the study's base scene (the quickstart at 320 x 180):
//!
//! ```sh
//! cargo run --release --example storage_error              # every 4th quickstart frame
//! cargo run --release --example storage_error -- 1 256     # every frame; and against
//!                                                          # a 256-spp geometry reference
//! ```
//!
//! For each method it builds every texture the whole shot needs (each frame prepared,
//! as a render does) in both storages and prints their bytes next to the polygon
//! models'. It renders the frames with both storages and prints the RMSE of the
//! quantised frames against the float ones over the flake pixels (those where the
//! float frame differs from the same frame with no flake), absolute and relative to
//! the float frame's flake light there (the RMS of float minus background). With a
//! second argument it also renders the study's two frames at 320 x 180 with the
//! geometry renderer at that many samples per pixel and prints each storage's
//! flake-pixel RMSE against it.

use std::path::Path;

use snowfall::config::Storage;
use snowfall::metrics::{compare, Shot};
use snowfall::{render_frame, Film, Frame, Integrator, Scene, SceneDesc};

fn scene_text(base: &str, method: &str, storage: &str, small: bool) -> String {
    let mut text = base.replace(
        "[texture]\n",
        &format!("[texture]\nmethod = \"{method}\"\nstorage = \"{storage}\"\n"),
    );
    if small {
        text = text
            .replace("width = 640", "width = 320")
            .replace("height = 360", "height = 180");
    }
    text
}

fn background(scene: &Scene, index: u32, integrator: Integrator) -> Film {
    render_frame(scene, &Frame::empty(index), integrator)
}

/// (absolute, relative) flake-pixel RMSE of `image` against `reference`.
fn flake_rmse(image: &Film, reference: &Film, back: &Film, exposure: f32) -> (f64, f64, usize) {
    let m = compare(
        Shot {
            pixels: &image.pixels,
            background: &back.pixels,
            width: image.width as usize,
        },
        Shot {
            pixels: &reference.pixels,
            background: &back.pixels,
            width: image.width as usize,
        },
        exposure,
    );
    // RMS of the reference's flake signal over the same pixels.
    let mut sq = 0.0f64;
    for (r, b) in reference.pixels.iter().zip(&back.pixels) {
        let d = (*r - *b) * exposure;
        if d.abs().max_element() > snowfall::metrics::FLAKE_EPS {
            sq += (d * d).to_array().iter().map(|&v| v as f64).sum::<f64>();
        }
    }
    let signal = (sq / (3 * m.flake_pixels.max(1)) as f64).sqrt();
    (
        m.rmse_flake,
        m.rmse_flake / signal.max(1e-12),
        m.flake_pixels,
    )
}

/// Bytes of a polygon model in memory, as `snowfall inspect` counts them: the polygon
/// list, every polygon's vertices and the materials.
fn mesh_bytes(p: &snowfall::flake::Prototype) -> usize {
    let (mesh, m) = (&p.mesh, &p.materials);
    std::mem::size_of_val(mesh)
        + mesh.polygons.capacity() * std::mem::size_of::<snowfall::flake::Polygon>()
        + mesh
            .polygons
            .iter()
            .map(|p| p.verts.capacity() * std::mem::size_of::<glam::Vec3>())
            .sum::<usize>()
        + std::mem::size_of_val(m)
        + m.list.capacity() * std::mem::size_of::<snowfall::flake::Material>()
        + m.of_polygon.capacity() * std::mem::size_of::<u32>()
}

fn build(text: &str) -> snowfall::Result<Scene> {
    let desc: SceneDesc = snowfall::parse_config(text, Path::new("configs/quickstart.toml"))?;
    Scene::new(&desc)
}

fn main() -> snowfall::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let every: u32 = args.first().and_then(|a| a.parse().ok()).unwrap_or(4);
    let reference_spp: Option<u32> = args.get(1).and_then(|a| a.parse().ok());
    let path = Path::new("configs/quickstart.toml");
    let base = std::fs::read_to_string(path).map_err(|e| snowfall::Error::io(path, &e))?;
    let plain = build(&base)?;
    let polygons: usize = plain.prototypes.iter().map(mesh_bytes).sum();
    let frames = plain.desc.output.frames;
    let exposure = plain.desc.output.exposure;
    println!("quickstart: {frames} frames; polygon models {polygons} B");
    println!(
        "{:<10} {:>12} {:>12} {:>8} {:>9} {:>9} {:>9} {:>12} {:>12}",
        "method",
        "float B",
        "quantized B",
        "ratio",
        "x models",
        "textures",
        "frames",
        "rmse",
        "relative"
    );
    for method in ["isotropic", "basic", "improved"] {
        let f = build(&scene_text(&base, method, "float", false))?;
        let q = build(&scene_text(&base, method, "quantized", false))?;
        assert_eq!(q.desc.texture.storage, Storage::Quantized);
        for k in 0..frames {
            f.prepare_frame(k);
            q.prepare_frame(k);
        }
        let (fb, qb) = (f.cache.bytes(), q.cache.bytes());
        if std::env::var_os("SNOWFALL_PARTS").is_some() {
            let mut parts = [0usize; 4];
            let (mut codes, mut slots, mut bricks) = (0, 0, 0);
            for r in q.cache.records() {
                if let snowfall::Texture::Quantized(t) = &*q.cache.get(r.prototype, r.level) {
                    let st = t.store();
                    for (a, b) in parts.iter_mut().zip(st.parts()) {
                        *a += b;
                    }
                    codes += st.codes();
                    slots += st.index.slots();
                    bricks += st.index.bricks();
                }
            }
            println!("  {method}: index/scales/codes/ids {parts:?}; {codes} codes, {slots} voxels, {bricks} bricks");
        }
        let built = q.cache.records().len();
        let integrator = Integrator::for_scene(&f.desc);
        let (mut sq, mut sq_rel, mut n) = (0.0f64, 0.0f64, 0usize);
        let mut shown = 0;
        for k in (0..frames).step_by(every.max(1) as usize) {
            let a = render_frame(&f, &f.prepare_frame(k), integrator);
            let b = render_frame(&q, &q.prepare_frame(k), integrator);
            let back = background(&f, k, integrator);
            let (e, rel, px) = flake_rmse(&b, &a, &back, exposure);
            sq += e * e * px as f64;
            sq_rel += rel * rel * px as f64;
            n += px;
            shown += 1;
        }
        let n = n.max(1) as f64;
        println!(
            "{:<10} {:>12} {:>12} {:>7.1}x {:>8.2}x {:>9} {:>9} {:>12.3e} {:>11.3}%",
            method,
            fb,
            qb,
            fb as f64 / qb as f64,
            qb as f64 / polygons as f64,
            built,
            shown,
            (sq / n).sqrt(),
            100.0 * (sq_rel / n).sqrt()
        );
    }
    if let Some(spp) = reference_spp {
        println!("\nstudy base scene (320 x 180, frames 0 and 1) against geometry at {spp} spp:");
        println!(
            "{:<10} {:>12} {:>12} {:>10} {:>12}",
            "method", "float rmse", "quant rmse", "change", "quant-float"
        );
        let g = build(&scene_text(&base, "improved", "float", true))?;
        let geometry = Integrator::Geometry { spp, level: false };
        let refs: Vec<(Film, Film)> = (0..2)
            .map(|k| {
                (
                    render_frame(&g, &g.prepare_frame(k), geometry),
                    background(&g, k, geometry),
                )
            })
            .collect();
        for method in ["isotropic", "basic", "improved"] {
            let f = build(&scene_text(&base, method, "float", true))?;
            let q = build(&scene_text(&base, method, "quantized", true))?;
            let integrator = Integrator::for_scene(&f.desc);
            let (mut ef, mut eq, mut ed) = (0.0, 0.0, 0.0);
            for (k, (r, back)) in refs.iter().enumerate() {
                let a = render_frame(&f, &f.prepare_frame(k as u32), integrator);
                let b = render_frame(&q, &q.prepare_frame(k as u32), integrator);
                ef += flake_rmse(&a, r, back, exposure).0 / 2.0;
                eq += flake_rmse(&b, r, back, exposure).0 / 2.0;
                let own = background(&f, k as u32, integrator);
                ed += flake_rmse(&b, &a, &own, exposure).1 / 2.0;
            }
            println!(
                "{:<10} {:>12.5} {:>12.5} {:>9.3}% {:>11.3}%",
                method,
                ef,
                eq,
                100.0 * (eq / ef - 1.0),
                100.0 * ed
            );
        }
    }
    Ok(())
}
