//! Sky visibility of the geometry renderer (issue 11, item 8; `[light]
//! ambient_occlusion`, `occlusion_rays`): off it changes nothing (the golden checksums
//! of tests/golden.rs are those of the renderer without it); an open plate sees the
//! whole sky from either side; a V-shaped trough sees the share of the sky that the
//! view factor of its two faces leaves; the bytes do not depend on the thread count.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use snowfall::config::{self, SceneDesc};
use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-occlusion", name)
}

fn load(dir: &Path, text: &str) -> SceneDesc {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    config::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn render(desc: &SceneDesc) -> Film {
    render_one(&Scene::new(desc).unwrap_or_else(|e| panic!("{e}")), 0)
}

/// A scene of one OBJ object `mesh` (size_mm 8, 0.2 m ahead) lit by the ambient term
/// alone (`intensity = 0`, `ambient = 1`, black sky), seen by the geometry renderer.
fn ambient_scene(dir: &Path, mesh: &str, object: &str, light: &str) -> String {
    std::fs::write(dir.join("mesh.obj"), mesh).unwrap();
    format!(
        r#"
[output]
width = 41
height = 41
frames = 1
[render]
renderer = "geometry"
spp = 4
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 2.5
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[light]
intensity = 0.0
ambient = 1.0
{light}
[snow]
density = 0
prototypes = 1
[[object]]
shape = "obj"
path = "mesh.obj"
size_mm = 8
position = [0.0, 0.0, 0.2]
{object}
"#
    )
}

/// Pixels lit by the ambient term with and without occlusion; `(mean ratio, count)`
/// over the pixels whose unoccluded value is at least half the brightest one (fully
/// covered).
fn visibility(dir: &Path, mesh: &str, object: &str, extra: &str) -> (f64, usize) {
    let off = render(&load(dir, &ambient_scene(dir, mesh, object, extra)));
    let on = render(&load(
        dir,
        &ambient_scene(
            dir,
            mesh,
            object,
            &format!("ambient_occlusion = true\n{extra}"),
        ),
    ));
    let peak = off.pixels.iter().map(|p| p.x).fold(0.0f32, f32::max);
    assert!(peak > 0.0, "the mesh is seen");
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (a, b) in off.pixels.iter().zip(&on.pixels) {
        if a.x >= 0.999 * peak {
            sum += (b.x / a.x) as f64;
            n += 1;
        }
    }
    (sum / n as f64, n)
}

const PLATE: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 4 3 2\n";

#[test]
fn an_open_plate_sees_the_whole_sky_from_either_side() {
    let dir = temp("plate");
    for rotation in [
        "",
        "rotation_deg = [0, 180, 0]",
        "rotation_deg = [30, 40, 0]",
    ] {
        let (v, n) = visibility(&dir, PLATE, rotation, "");
        assert!(n > 100, "{rotation}: {n} pixels");
        assert!((v - 1.0).abs() < 1e-6, "{rotation}: visibility {v}");
    }
}

/// Two 1 x 8 strips meeting at a right angle along the y axis, opening toward the
/// camera (the bisector is the view axis).
const TROUGH: &str = "v 0 -4 0\nv 0 4 0\nv -0.7071068 4 -0.7071068\nv -0.7071068 -4 -0.7071068\n\
v 0.7071068 -4 -0.7071068\nv 0.7071068 4 -0.7071068\nf 1 2 3 4\nf 1 5 6 2\n";

#[test]
fn a_right_angled_trough_sees_the_sky_its_view_factor_leaves() {
    // For an infinitely long trough of two strips of width w at 90 degrees, a line
    // at distance x from the crease sees the other strip with the view factor
    // F = (1 - x / sqrt(x^2 + w^2)) / 2, so its sky visibility averaged over a face is
    // 1 - (2 - sqrt 2) / 2 = sqrt(2) / 2 = 0.707. The strips are 8 w long: the open
    // ends let a little more sky in, and the fully covered pixels leave out the
    // strips' outer rims, which see the most (measured: 0.705). The camera sees both
    // faces at 45 degrees, so a pixel's share of a face is its share of the area.
    let dir = temp("trough");
    let (v, n) = visibility(&dir, TROUGH, "", "occlusion_rays = 256");
    eprintln!("trough: mean sky visibility {v:.4} over {n} pixels (infinite trough: 0.7071)");
    assert!(n > 100, "{n} pixels");
    assert!((0.70..0.76).contains(&v), "visibility {v}");
}

#[test]
fn occlusion_off_or_without_ambient_changes_nothing() {
    let base = common::small_with(&[("render", "renderer = \"geometry\"\nspp = 2")]);
    let off = render(&base);
    let explicit = common::small_with(&[
        ("render", "renderer = \"geometry\"\nspp = 2"),
        ("light", "ambient_occlusion = false\nocclusion_rays = 3"),
    ]);
    assert_eq!(off.pixels, render(&explicit).pixels);
    // With no ambient there is nothing to occlude.
    let dark = |ao: &str| {
        render(&common::small_with(&[
            ("render", "renderer = \"geometry\"\nspp = 2"),
            ("light", &format!("ambient = 0.0\n{ao}")),
        ]))
        .pixels
    };
    assert_eq!(dark(""), dark("ambient_occlusion = true"));
    // On, the ambient light can only fall.
    let on = render(&common::small_with(&[
        ("render", "renderer = \"geometry\"\nspp = 2"),
        ("light", "ambient_occlusion = true\nshadows = true"),
    ]));
    assert!(on
        .pixels
        .iter()
        .zip(&off.pixels)
        .all(|(a, b)| a.cmple(*b + 1e-6).all()));
    assert_ne!(on.pixels, off.pixels);
}

#[test]
fn occluded_bytes_do_not_depend_on_threads() {
    let dir = temp("threads");
    let config = dir.join("scene.toml");
    std::fs::write(
        &config,
        common::edit(
            common::SMALL,
            &[(
                "light",
                "ambient_occlusion = true\nshadows = true\nocclusion_rays = 8",
            )],
        ),
    )
    .unwrap();
    let run = |out: &Path, threads: &str| {
        let status = Command::new(env!("CARGO_BIN_EXE_snowfall"))
            .arg("render")
            .arg(&config)
            .arg("--out")
            .arg(out)
            .args(["--quiet", "--renderer", "geometry", "--spp", "3"])
            .args(["--frames", "0", "--threads", threads])
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        std::fs::read(out.join("frame_0000.png")).unwrap()
    };
    assert_eq!(run(&dir.join("one"), "1"), run(&dir.join("two"), "2"));
}
