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
fn the_volume_renderer_without_the_key_or_the_ambient_is_unchanged() {
    let off = render(&common::small_with(&[]));
    let explicit = render(&common::small_with(&[(
        "light",
        "ambient_occlusion = false",
    )]));
    assert_eq!(off.pixels, explicit.pixels);
    let dark = |ao: &str| {
        render(&common::small_with(&[(
            "light",
            &format!("ambient = 0.0\n{ao}"),
        )]))
        .pixels
    };
    assert_eq!(dark(""), dark("ambient_occlusion = true"));
    // On, the ambient light can only fall, and it does somewhere.
    let on = render(&common::small_with(&[(
        "light",
        "ambient_occlusion = true",
    )]));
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
    let run = |out: &Path, threads: &str, renderer: &str| {
        let status = Command::new(env!("CARGO_BIN_EXE_snowfall"))
            .arg("render")
            .arg(&config)
            .arg("--out")
            .arg(out)
            .args(["--quiet", "--renderer", renderer, "--spp", "3"])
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
    for renderer in ["geometry", "volume"] {
        assert_eq!(
            run(&dir.join(format!("{renderer}-one")), "1", renderer),
            run(&dir.join(format!("{renderer}-two")), "2", renderer),
            "{renderer}"
        );
    }
}

/// `configs/helix.toml` lit by the ambient term alone (`intensity = 0`) on a black
/// sky, `size` pixels square, drawn by `renderer` (`method` for the volume one),
/// with `light` added.
fn helix(size: u32, renderer: &str, method: &str, light: &str) -> SceneDesc {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/helix.toml"))
            .unwrap();
    let text = text
        .replace("width = 320", &format!("width = {size}"))
        .replace("height = 320", &format!("height = {size}"))
        .replace(
            "method = [\"isotropic\", \"basic\", \"improved\"]",
            &format!("method = \"{method}\""),
        )
        .replace("intensity = 0.8", &format!("intensity = 0.0\n{light}"))
        .replace("top = [0.02, 0.02, 0.03]", "top = [0.0, 0.0, 0.0]")
        .replace("bottom = [0.02, 0.02, 0.03]", "bottom = [0.0, 0.0, 0.0]")
        .replace(
            "[camera]",
            &format!("[render]\nrenderer = \"{renderer}\"\nspp = 16\n[camera]"),
        );
    common::scene(&text)
}

/// `(light ratio, RMSE / mean)` of `test` against `reference` over the rows
/// `rows` (on a black sky every pixel's light is the flakes'): the ratio of the
/// summed light, and the per-pixel RMSE over the pixels either shows as a share of
/// the reference's mean over them (channels summed).
fn compare(test: &Film, reference: &Film, rows: std::ops::Range<u32>) -> (f64, f64) {
    compare_blocks(test, reference, rows, 1)
}

/// [`compare`] after averaging `b` x `b` blocks of pixels.
fn compare_blocks(test: &Film, reference: &Film, rows: std::ops::Range<u32>, b: u32) -> (f64, f64) {
    let (test, reference) = (boxed(test, b), boxed(reference, b));
    let rows = rows.start / b..rows.end / b;
    let w = reference.width;
    let (mut a, mut b, mut sq, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for y in rows {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let (t, r) = (
                test.pixels[i].element_sum() as f64,
                reference.pixels[i].element_sum() as f64,
            );
            if t > 1e-6 || r > 1e-6 {
                a += t;
                b += r;
                sq += (t - r) * (t - r);
                n += 1;
            }
        }
    }
    (a / b, (sq / n as f64).sqrt() / (b / n as f64))
}

/// `film` averaged over `b` x `b` blocks (the last partial ones dropped).
fn boxed(film: &Film, b: u32) -> Film {
    let (w, h) = (film.width / b, film.pixels.len() as u32 / film.width / b);
    let mut out = film.clone();
    out.width = w;
    out.pixels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let mut s = glam::Vec3::ZERO;
            for dy in 0..b {
                for dx in 0..b {
                    s += film.pixels[((y * b + dy) * film.width + x * b + dx) as usize];
                }
            }
            s / (b * b) as f32
        })
        .collect();
    out
}

/// The aggregate of tests/mitsuba.rs, 160 x 160, lit by the ambient term alone on a
/// black sky.
fn aggregate(renderer: &str, method: &str, light: &str) -> SceneDesc {
    common::scene(&format!(
        r#"
[output]
width = 160
height = 160
frames = 1
[render]
renderer = "{renderer}"
spp = 16
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 20
near = 0.01
far = 10
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[snow]
count = 0
prototypes = 1
mix = {{ aggregate = 1 }}
[texture]
method = "{method}"
[light]
direction = [-0.3, -0.5, 0.8]
intensity = 0.0
ambient = 0.25
{light}
[[object]]
shape = "flake"
position = [0.0, 0.0, 0.03]
rotation_deg = [30, 20, 0]
"#
    ))
}

/// What the key does to the volume renderer against the geometry renderer on one
/// ambient-only scene.
#[derive(Debug)]
struct Measured {
    /// The geometry renderer's mean sky visibility (occluded / open light), over the
    /// image and its upper and lower halves.
    geometry: [f64; 3],
    /// The same for the volume renderer.
    volume: [f64; 3],
    /// Volume without and with the key against the occluded geometry: light
    /// ratio, the same over the upper half, RMSE per pixel and after 8 x 8 averaging.
    off: [f64; 4],
    on: [f64; 4],
}

fn measure(scene: impl Fn(&str, &str, &str) -> SceneDesc, method: &str) -> Measured {
    let geometry = render(&scene("geometry", method, "ambient_occlusion = true"));
    let open = render(&scene("geometry", method, ""));
    let off = render(&scene("volume", method, ""));
    let on = render(&scene("volume", method, "ambient_occlusion = true"));
    let h = geometry.pixels.len() as u32 / geometry.width;
    let halves = |a: &Film, b: &Film| [0..h, 0..h / 2, h / 2..h].map(|rows| compare(a, b, rows).0);
    let against = |v: &Film| {
        [
            compare(v, &geometry, 0..h).0,
            compare(v, &geometry, 0..h / 2).0,
            compare(v, &geometry, 0..h).1,
            compare_blocks(v, &geometry, 0..h, 8).1,
        ]
    };
    Measured {
        geometry: halves(&geometry, &open),
        volume: halves(&on, &off),
        off: against(&off),
        on: against(&on),
    }
}

fn print(name: &str, method: &str, m: &Measured) {
    eprintln!(
        "| {name} | {method} | {:.3} ({:.3} / {:.3}) | {:.3} ({:.3} / {:.3}) | {:.3} / {:.3} | {:.3} / {:.3} | {:.1} % / {:.1} % | {:.1} % / {:.1} % |",
        m.geometry[0], m.geometry[1], m.geometry[2],
        m.volume[0], m.volume[1], m.volume[2],
        m.off[0], m.on[0], m.off[1], m.on[1],
        100.0 * m.off[2], 100.0 * m.on[2], 100.0 * m.off[3], 100.0 * m.on[3],
    );
}

#[test]
fn the_volume_helix_sees_the_sky_the_geometry_renderer_sees() {
    // Ambient only, 120 x 120: what the key changes. The reference is the geometry
    // renderer with occlusion (16 spp, 16 rays). On this scene the volume renderer's
    // open ambient is already 0.90 of the geometry's (its plates are not opaque at
    // gamma 1), so its light with the key can come no closer than that; its sky
    // visibility (with / without) is held to the geometry's. The basic type's open
    // ambient is 0.69 of the geometry's here, so the key, which can only darken,
    // takes its mean light further away: for it only the visibility is held.
    let scene = |r: &str, m: &str, l: &str| helix(120, r, m, l);
    for method in ["improved", "basic"] {
        let m = measure(scene, method);
        print("helix 120", method, &m);
        if method == "improved" {
            let (off, on) = ((m.off[0] - 1.0).abs(), (m.on[0] - 1.0).abs());
            assert!(on < off, "{method}: closer with the key: {m:?}");
            assert!(on < 0.15, "{method}: light ratio {m:?}");
        }
        assert!(
            (m.volume[0] / m.geometry[0] - 1.0).abs() < 0.03,
            "{method}: visibility {m:?}"
        );
        assert!(
            (m.volume[1] / m.geometry[1] - 1.0).abs() < 0.08,
            "{method}: undersides {m:?}"
        );
    }
}

/// The table of docs/method.md §12: `cargo test --release --test occlusion --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn sky_visibility_table() {
    eprintln!("| scene | method | geometry V (upper / lower) | volume V (upper / lower) | light ratio off / on | upper half off / on | RMSE off / on | 8x8 off / on |");
    for method in ["improved", "basic", "isotropic"] {
        let m = measure(|r: &str, me: &str, l: &str| helix(320, r, me, l), method);
        print("helix", method, &m);
    }
    for method in ["improved", "basic", "isotropic"] {
        print("aggregate", method, &measure(aggregate, method));
    }
}
