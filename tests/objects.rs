//! Objects placed by hand (`[[object]]`): a generated flake or an OBJ mesh at a given
//! place, still or moving, drawn where the camera says, and broken object entries
//! refused with the key that is wrong.

mod common;

use std::path::{Path, PathBuf};

use glam::Vec3;
use snowfall::config;
use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

const BASE: &str = r#"
[output]
width = 64
height = 48
frames = 10
fps = 10
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 10
[snow]
density = 0
prototypes = 2
size_mm = [5.0, 5.0]
[texture]
resolution = 32
# The defaults these tests were written against (before the defaults study).
method = "isotropic"
lod_bias = 0
[shading]
gamma = 2.0
"#;

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-obj", name)
}

fn scene_in(dir: &Path, text: &str) -> Scene {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let desc = config::load(&path).unwrap_or_else(|e| panic!("{e}"));
    Scene::new(&desc).unwrap_or_else(|e| panic!("{e}"))
}

/// Brightness-weighted centroid (x, y in pixels) of what is brighter than the sky,
/// and the summed excess.
fn centroid(film: &Film, sky: &Film) -> (f32, f32, f32) {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for (i, (p, s)) in film.pixels.iter().zip(&sky.pixels).enumerate() {
        let w = (*p - *s).element_sum().max(0.0);
        sx += w * (i % film.width as usize) as f32;
        sy += w * (i / film.width as usize) as f32;
        sw += w;
    }
    (sx / sw.max(1e-9), sy / sw.max(1e-9), sw)
}

#[test]
fn a_placed_flake_appears_where_the_camera_puts_it_and_moves() {
    let dir = temp("flake");
    let sky = render_one(&scene_in(&dir, BASE), 0);
    let text = format!(
        "{BASE}\n[[object]]\nshape = \"flake\"\nprototype = 1\nposition = [-0.01, 0.0, 0.2]\nvelocity = [0.02, 0.0, 0.0]\nrotation_deg = [0, 0, 30]\n"
    );
    let scene = scene_in(&dir, &text);
    assert_eq!(scene.objects.len(), 1);
    let a = render_one(&scene, 0);
    let b = render_one(&scene, 9);
    let (ax, ay, aw) = centroid(&a, &sky);
    let (bx, by, bw) = centroid(&b, &sky);
    assert!(aw > 1.0 && bw > 1.0, "visible: {aw} {bw}");
    // Looking along +z with y up, world +x is to the image's left (right-handed).
    // At 0.2 m a 10 degree vertical field of view spans 2 * 0.2 * tan(5 deg) = 0.035 m
    // over 48 pixels, so x = -0.01 m is 13.7 px right of the centre; 0.9 s later the
    // flake has moved 0.018 m, 24.7 px, to the left.
    let px_per_m = 48.0 / (2.0 * 0.2 * (5f32).to_radians().tan());
    assert!((ax - (32.0 + 0.01 * px_per_m)).abs() < 2.0, "x {ax}");
    assert!(
        (bx - ax + 0.018 * px_per_m).abs() < 2.0,
        "moved {ax} -> {bx}"
    );
    assert!(
        (ay - 24.0).abs() < 2.0 && (by - 24.0).abs() < 2.0,
        "y {ay} {by}"
    );
}

#[test]
fn an_obj_mesh_is_drawn_and_scaled_to_its_size() {
    let dir = temp("mesh");
    std::fs::write(
        dir.join("plate.obj"),
        "# a square plate\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n",
    )
    .unwrap();
    let sky = render_one(&scene_in(&dir, BASE), 0);
    let text = format!(
        "{BASE}\n[[object]]\nshape = \"obj\"\npath = \"plate.obj\"\nsize_mm = 8\nposition = [0.0, 0.0, 0.2]\n"
    );
    let scene = scene_in(&dir, &text);
    assert_eq!(
        scene.prototypes.len(),
        3,
        "two snow prototypes and the mesh"
    );
    let mesh = &scene.prototypes[2].mesh;
    assert!(
        (mesh.area() - 64.0).abs() < 1e-3,
        "8 mm square: {}",
        mesh.area()
    );
    let film = render_one(&scene, 0);
    let (x, y, w) = centroid(&film, &sky);
    assert!(
        w > 1.0 && (x - 31.5).abs() < 1.0 && (y - 23.5).abs() < 1.0,
        "{x} {y} {w}"
    );
    // The square covers 8 mm of the 35 mm field: about 11 pixels across.
    let lit = film
        .pixels
        .iter()
        .zip(&sky.pixels)
        .filter(|(p, s)| (**p - **s).max_element() > 0.02)
        .count();
    assert!((90..=170).contains(&lit), "{lit} pixels");
    let _ = Vec3::ZERO;
}

#[test]
fn broken_objects_are_refused_with_their_key() {
    let dir = temp("bad");
    for (extra, key, part) in [
        (
            "shape = \"flake\"\nprototype = 2",
            "object[0].prototype",
            "out of range",
        ),
        ("shape = \"obj\"", "object[0].path", "missing"),
        (
            "shape = \"obj\"\npath = \"nowhere.obj\"",
            "object[0].path",
            "no such file",
        ),
        (
            "shape = \"flak\"",
            "object[0].shape",
            "did you mean \"flake\"",
        ),
        (
            "shape = \"flake\"\npositon = [0, 0, 1]",
            "object[0].positon",
            "did you mean `position`",
        ),
    ] {
        let path = dir.join("bad.toml");
        std::fs::write(&path, format!("{BASE}\n[[object]]\n{extra}\n")).unwrap();
        let err = config::load(&path).map(|_| ()).unwrap_err();
        let text = err.to_string();
        assert_eq!(err.exit_code(), 2);
        assert!(text.contains(key) && text.contains(part), "{text}");
    }
    std::fs::write(dir.join("broken.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 7\n").unwrap();
    let path = dir.join("mesh.toml");
    std::fs::write(
        &path,
        format!("{BASE}\n[[object]]\nshape = \"obj\"\npath = \"broken.obj\"\n"),
    )
    .unwrap();
    let desc = config::load(&path).unwrap();
    let err = Scene::new(&desc).map(|_| ()).unwrap_err();
    assert!(
        err.to_string().contains("broken.obj") && err.to_string().contains("line 3"),
        "{err}"
    );
}

#[test]
fn objects_out_of_range_are_skipped_not_crashed_on() {
    let dir = temp("far");
    let text = format!(
        "{BASE}\n[[object]]\nposition = [0.0, 0.0, 1e7]\n[[object]]\nposition = [0.0, 0.0, 0.3]\nvelocity = [0.0, 0.0, 1000.0]\n[[object]]\nposition = [0.0, 0.0, -0.3]\n"
    );
    let scene = scene_in(&dir, &text);
    for k in [0, 9] {
        let film = render_one(&scene, k);
        assert!(film.pixels.iter().all(|p| p.is_finite()));
    }
}

#[test]
fn a_material_library_that_is_not_a_file_is_refused() {
    let dir = temp("mtl");
    std::fs::create_dir_all(dir.join("lib.mtl")).unwrap();
    std::fs::write(
        dir.join("m.obj"),
        "mtllib lib.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let err = snowfall::flake::obj::load_obj(&dir.join("m.obj"))
        .map(|_| ())
        .unwrap_err();
    assert!(err.to_string().contains("not a regular file"), "{err}");
}

/// `BASE` over a black sky, so the light a flake adds is its own colour.
fn black_sky() -> String {
    format!("{BASE}\n[sky]\ntop = [0, 0, 0]\nbottom = [0, 0, 0]\n")
}

#[test]
fn the_isotropic_helix_mixes_its_green_tops_and_red_undersides_everywhere() {
    // Figure 29 of the source: the conventional (isotropic) texture shows the helix
    // in one mixed colour, top and bottom alike.
    let dir = temp("helix");
    let base = black_sky();
    let sky = render_one(&scene_in(&dir, &base), 0);
    let text = format!(
        "{base}\n[[object]]\nshape = \"helix\"\nsize_mm = 8\nposition = [0.0, 0.0, 0.07]\n"
    );
    let film = render_one(&scene_in(&dir, &text), 0);
    let (top, bottom, sum) = common::red_green_balance(&film, Some(&sky));
    assert!(
        top.abs() < 0.05 && bottom.abs() < 0.05,
        "red-green balance top {top}, bottom {bottom}"
    );
    assert!(
        sum.x > 3.0 * sum.z && sum.y > 3.0 * sum.z,
        "yellow: {sum:?}"
    );
}

#[test]
fn an_obj_material_colours_the_mesh() {
    let dir = temp("colour");
    std::fs::write(dir.join("m.mtl"), "newmtl blue\nKd 0.1 0.2 0.9\n").unwrap();
    std::fs::write(
        dir.join("plate.obj"),
        "mtllib m.mtl\nusemtl blue\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n",
    )
    .unwrap();
    let base = black_sky();
    let sky = render_one(&scene_in(&dir, &base), 0);
    let text = format!(
        "{base}\n[[object]]\nshape = \"obj\"\npath = \"plate.obj\"\nposition = [0.0, 0.0, 0.2]\n"
    );
    let film = render_one(&scene_in(&dir, &text), 0);
    let (_, _, sum) = common::red_green_balance(&film, Some(&sky));
    let ratio = sum / sum.z;
    assert!(
        (ratio.x - 0.1 / 0.9).abs() < 0.02 && (ratio.y - 0.2 / 0.9).abs() < 0.02,
        "{ratio:?}"
    );
}

#[test]
fn an_object_with_a_level_is_drawn_at_that_level_whatever_its_distance() {
    let dir = temp("level");
    let frame_of = |level: &str| {
        let text = BASE.replace("fps = 10\n", "fps = 10\nview = \"level\"\n")
            + &format!("\n[[object]]\nposition = [0.0, 0.0, 0.1]\n{level}\n");
        let scene = scene_in(&dir, &text);
        let frame = scene.prepare(0, snowfall::accel::FlakeBvh::new(), &mut Default::default());
        assert_eq!(frame.instances.len(), 1);
        (frame.instances[0].level, render_one(&scene, 0))
    };
    let (picked, _) = frame_of("");
    for forced in [0u32, 3, 5] {
        let (level, film) = frame_of(&format!("level = {forced}"));
        assert_eq!(level, forced, "picked by footprint: {picked}");
        // The level view paints the object in its level's colour.
        let sum: Vec3 = film.pixels.iter().copied().sum();
        let colour = snowfall::integrator::level_colour(forced);
        let cos = sum.normalize().dot(colour.normalize());
        assert!(cos > 0.999, "level {forced}: {sum:?} vs {colour:?}");
    }
}
