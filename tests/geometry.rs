//! The geometry reference renderer (issue 4, item 1): a flat plate matches the
//! analytic radiance of the shading model, front and back colours land on the right
//! sides, the image converges as the samples per pixel grow, the bytes do not depend
//! on the thread count, and a default scene is finite everywhere.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::Vec3;
use snowfall::config::{self, SceneDesc};
use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-geometry", name)
}

fn load(dir: &Path, text: &str) -> SceneDesc {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    config::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn render(desc: &SceneDesc) -> Film {
    render_one(&Scene::new(desc).unwrap_or_else(|e| panic!("{e}")), 0)
}

/// A 33 x 33 image (its centre pixel's centre ray is the view axis) of an 8 mm
/// square plate 0.2 m ahead, its front (the face's normal, wound clockwise in the
/// file as seen from the camera... i.e. `f 1 4 3 2`) toward the camera.
fn plate_scene(dir: &Path, light_dir: Vec3, extra: &str, mtl: Option<&str>) -> String {
    let usemtl = match mtl {
        Some(m) => {
            std::fs::write(dir.join("plate.mtl"), m).unwrap();
            "mtllib plate.mtl\nusemtl two\n"
        }
        None => "",
    };
    std::fs::write(
        dir.join("plate.obj"),
        format!("{usemtl}v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 4 3 2\n"),
    )
    .unwrap();
    format!(
        r#"
[output]
width = 33
height = 33
frames = 1
[render]
renderer = "geometry"
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 10
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[light]
direction = [{}, {}, {}]
intensity = 2.0
ambient = 0.5
[shading]
c_iso = 0.1
c_diffuse = 0.7
c_specular = 0.2
phong_exponent = 8
albedo = [0.9, 0.8, 0.7]
[snow]
density = 0
prototypes = 1
[texture]
resolution = 16
[[object]]
shape = "obj"
path = "plate.obj"
size_mm = 8
position = [0.0, 0.0, 0.2]
{extra}
"#,
        light_dir.x, light_dir.y, light_dir.z
    )
}

fn centre(film: &Film) -> Vec3 {
    film.pixels[(film.height / 2 * film.width + film.width / 2) as usize]
}

#[test]
fn a_flat_plate_matches_the_analytic_radiance() {
    // The shading model on one side of unit projected area, with the plate's normal
    // N = the eye direction E and the light at angle theta from N in the plane of N:
    // cos theta = c, mirror direction R with E . R = c, so
    // L = albedo (I (C_i + C_d c + C_s c^n) + I_a C_d)   (snow: Kd = 1).
    let dir = temp("analytic");
    for (angle_deg, spp) in [(0.0f32, 1), (35.0, 1), (60.0, 16)] {
        let a = angle_deg.to_radians();
        // The light travels toward +z, tilted down by `a` (it comes from above the
        // camera): to_light = (0, sin a, -cos a).
        let travel = Vec3::new(0.0, -a.sin(), a.cos());
        let text = plate_scene(&dir, travel, "", None);
        let mut desc = load(&dir, &text);
        desc.render.spp = spp;
        let c = a.cos();
        let per_unit = 2.0 * (0.1 + 0.7 * c + 0.2 * c.powf(8.0)) + 0.5 * 0.7;
        let expected = Vec3::new(0.9, 0.8, 0.7) * per_unit;
        let got = centre(&render(&desc));
        let rel = ((got - expected).abs() / expected).max_element();
        assert!(
            rel < 1e-4,
            "angle {angle_deg}, spp {spp}: {got} vs {expected} ({rel:e})"
        );
    }
}

#[test]
fn the_front_and_back_colours_show_on_their_sides() {
    let dir = temp("sides");
    // Front red, back green, no specular: the colour alone tells the side.
    let mtl = "newmtl two\nKd 0.8 0 0\nKd_back 0 0.6 0\n";
    let light = Vec3::new(0.0, 0.0, 1.0);
    let front = render(&load(&dir, &plate_scene(&dir, light, "", Some(mtl))));
    let c = centre(&front);
    assert!(c.x > 0.1 && c.y == 0.0 && c.z == 0.0, "front: {c}");
    // Turned about y by 180 degrees, the plate shows its back to the camera.
    let turned = plate_scene(&dir, light, "rotation_deg = [0, 180, 0]", Some(mtl));
    let back = render(&load(&dir, &turned));
    let c = centre(&back);
    assert!(c.y > 0.1 && c.x == 0.0 && c.z == 0.0, "back: {c}");
    // The light comes from the camera's side: the back is lit head-on (no specular:
    // the MTL has no Ks), Kd_back (I (C_i + C_d) + I_a C_d) albedo_g.
    let expected = 0.6 * (2.0 * (0.1 + 0.7) + 0.5 * 0.7) * 0.8;
    assert!(
        (c.y - expected).abs() < 1e-4 * expected,
        "{} vs {expected}",
        c.y
    );
    // Lit from behind, the front keeps its isotropic and ambient terms:
    // Kd (I C_i + I_a C_d) albedo_r.
    let behind = plate_scene(&dir, -light, "", Some(mtl));
    let c = centre(&render(&load(&dir, &behind)));
    let expected = 0.8 * (2.0 * 0.1 + 0.5 * 0.7) * 0.9;
    assert!(
        (c.x - expected).abs() < 1e-4 * expected,
        "{} vs {expected}",
        c.x
    );
}

fn rmse(a: &Film, b: &Film) -> f64 {
    let sum: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (*p - *q).length_squared() as f64)
        .sum();
    (sum / a.pixels.len() as f64).sqrt()
}

#[test]
fn the_image_converges_as_the_samples_grow() {
    let dir = temp("converge");
    let text = r#"
[output]
width = 40
height = 30
frames = 1
[render]
renderer = "geometry"
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 4
[light]
shadows = true
[snow]
density = 0
prototypes = 1
[texture]
resolution = 16
[[object]]
shape = "helix"
size_mm = 10
position = [0.0, 0.0, 0.2]
rotation_deg = [30, 20, 0]
"#;
    let base = load(&dir, text);
    let at = |spp: u32| {
        let mut desc = base.clone();
        desc.render.spp = spp;
        render(&desc)
    };
    let reference = at(1024);
    let errors: Vec<f64> = [4, 16, 64]
        .iter()
        .map(|&n| rmse(&at(n), &reference))
        .collect();
    // Jittered m x m strata over pixels cut by edges: the error falls like about
    // N^-0.75, a factor 8 from 4 to 64 samples (measured: 0.0153, 0.0058, 0.0020, a
    // factor 7.7); plain random sampling would give N^-0.5, a factor 4. Bound: 4.
    assert!(
        errors[0] > 0.0 && errors[0] >= 4.0 * errors[2] && errors[1] < errors[0],
        "RMSE at 4, 16, 64 spp: {errors:?}"
    );
}

#[test]
fn the_bytes_do_not_depend_on_threads_or_the_frames_rendered() {
    let dir = temp("threads");
    let config = dir.join("scene.toml");
    std::fs::write(&config, common::SMALL).unwrap();
    let run = |out: &Path, frames: &str, threads: &str| {
        let status = Command::new(env!("CARGO_BIN_EXE_snowfall"))
            .arg("render")
            .arg(&config)
            .arg("--out")
            .arg(out)
            .args(["--quiet", "--renderer", "geometry", "--spp", "5"])
            .args(["--frames", frames, "--threads", threads])
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
    };
    let (one, two, alone) = (dir.join("one"), dir.join("two"), dir.join("alone"));
    run(&one, "0..2", "1");
    run(&two, "0..2", "2");
    run(&alone, "1", "2");
    for name in ["frame_0000.png", "frame_0001.png"] {
        let a = std::fs::read(one.join(name)).unwrap();
        assert_eq!(a, std::fs::read(two.join(name)).unwrap(), "{name}");
    }
    let a = std::fs::read(one.join("frame_0001.png")).unwrap();
    assert_eq!(a, std::fs::read(alone.join("frame_0001.png")).unwrap());
}

#[test]
fn a_default_scene_is_finite_everywhere() {
    let desc = common::scene(
        "[output]\nwidth = 64\nheight = 36\n[render]\nrenderer = \"geometry\"\n[light]\nshadows = true\n",
    );
    let scene = Scene::new(&desc).unwrap();
    let film = render_one(&scene, 0);
    assert!(film.pixels.iter().all(|p| p.is_finite()));
    // The geometry renderer reads no texture, so none is built.
    assert!(scene.cache.records().is_empty() && scene.cache.voxelization_records().is_empty());
    let sky = scene.desc.sky.top;
    assert!(
        film.pixels.iter().any(|p| (*p - sky).length() > 1e-3),
        "some flake is drawn"
    );
}

#[test]
fn a_faded_flake_covers_its_fade_of_the_pixels_and_of_the_shadow() {
    // Two plates, one 4 mm behind the other along the light, both faced to the
    // camera; the front one is given fade f (as Scene::fade gives a snow flake near
    // the ends of the range). Over 256 samples a pixel sees it with probability f:
    // its light is f of the whole plate's, and the plate behind, where the front one
    // shadowed it, gets back 1 - f of its light.
    let dir = temp("fade");
    let second = "[[object]]\nshape = \"obj\"\npath = \"plate.obj\"\nsize_mm = 8\n\
                  position = [0.0, 0.0, 0.24]\n";
    let text = plate_scene(&dir, Vec3::new(0.0, 0.0, 1.0), second, None)
        .replace(
            "renderer = \"geometry\"\n",
            "renderer = \"geometry\"\nspp = 256\n",
        )
        .replace("[light]\n", "[light]\nshadows = true\n");
    let desc = load(&dir, &text);
    let scene = Scene::new(&desc).unwrap();
    let integrator = snowfall::integrator::Integrator::for_scene(&desc);
    let frame = scene.prepare_frame(0);
    assert_eq!(frame.instances.len(), 2);
    let front = frame
        .instances
        .iter()
        .position(|i| i.distance < 0.22)
        .unwrap();
    let draw = |fade: f32| {
        let mut f = scene.prepare_frame(0);
        f.instances[front].density_scale = fade;
        snowfall::render::render_frame(&scene, &f, integrator)
    };
    let whole = draw(1.0);
    let gone = draw(0.0);
    let light = |film: &Film| -> f64 { film.pixels.iter().map(|p| (p.x + p.y + p.z) as f64).sum() };
    let (l1, l0) = (light(&whole), light(&gone));
    assert!(
        l0 > 0.0 && l1 > 0.0 && (l1 - l0).abs() > 0.05 * l1,
        "{l1} {l0}"
    );
    for fade in [0.25f32, 0.5, 0.75] {
        let l = light(&draw(fade));
        let want = l0 + fade as f64 * (l1 - l0);
        assert!(
            (l - want).abs() < 0.02 * (l1 - l0).abs() + 1e-3 * l1,
            "fade {fade}: light {l}, want {want} (whole {l1}, gone {l0})"
        );
    }
}
