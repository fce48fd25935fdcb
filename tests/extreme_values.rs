//! Issue 16, class 1: a value the config allows never gives a garbage frame. Every
//! numeric key of the scene schema at both ends of its allowed range (and values
//! the issue found: an `up` of 1e-23 or 3e38, a target a denormal away from the
//! position, an fps of 1.4e-45) renders finite, non-negative pixels, after the
//! exposure too, and where the scene has a flake in view, pixels that differ from
//! the same frame with no flake (the flakes did not vanish). Values outside the
//! range that the issue's examples used (`fov_deg = 1e-43`) are refused with exit 2
//! naming the key, and `export` writes no `null` (no NaN) for the extreme cameras.

mod common;

use snowfall::integrator::Integrator;
use snowfall::render::{render_frame, render_one};
use snowfall::scene::{Frame, Scene};

/// A 32 x 32 view of a few falling flakes and one flake object 0.25 m ahead.
const BASE: &str = r#"
[output]
width = 32
height = 32
frames = 4
fps = 12
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 12
near = 0.05
far = 2.0
[sky]
[light]
[shading]
[snow]
count = 60
prototypes = 2
size_mm = [4.0, 6.0]
[snow.dendrite]
[snow.plate]
[snow.aggregate]
[fall]
[texture]
resolution = 16
method = "isotropic"
[reduction]
[render]
[[object]]
position = [0.0, 0.0, 0.25]
rotation_deg = [70, 20, 0]
"#;

/// One case: a name, edits of `BASE` (section, keys), the frame to render, and
/// whether a flake is in view (the frame must then differ from the empty one).
struct Case {
    name: String,
    edits: Vec<(&'static str, String)>,
    frame: u32,
    flakes: bool,
}

fn case(name: &str, edits: &[(&'static str, &str)]) -> Case {
    Case {
        name: name.to_string(),
        edits: edits.iter().map(|(s, k)| (*s, k.to_string())).collect(),
        frame: 0,
        flakes: true,
    }
}

impl Case {
    fn frame(mut self, k: u32) -> Case {
        self.frame = k;
        self
    }
    fn no_flake_in_view(mut self) -> Case {
        self.flakes = false;
        self
    }
}

/// Renders `c` and checks its pixels; `Err` with what went wrong.
fn check(c: &Case) -> Result<(), String> {
    let edits: Vec<(&str, &str)> = c.edits.iter().map(|(s, k)| (*s, k.as_str())).collect();
    // `snow.density` replaces the base's `count`.
    let base = if edits
        .iter()
        .any(|(s, k)| *s == "snow" && k.contains("density"))
    {
        BASE.replace("count = 60\n", "")
    } else {
        BASE.to_string()
    };
    let text = common::edit(&base, &edits);
    let desc = snowfall::config::parse(&text, std::path::Path::new("extreme.toml"))
        .map_err(|e| format!("refused: {e}"))?;
    let exposure = desc.output.exposure;
    let scene = Scene::new(&desc).map_err(|e| format!("scene: {e}"))?;
    let film = render_one(&scene, c.frame);
    for (i, p) in film.pixels.iter().enumerate() {
        let q = *p * exposure;
        if !(p.is_finite() && q.is_finite() && p.min_element() >= 0.0) {
            return Err(format!("pixel {i} is {p:?} ({q:?} after the exposure)"));
        }
    }
    if c.flakes {
        let empty = render_frame(
            &scene,
            &Frame::empty(c.frame),
            Integrator::for_scene(&scene.desc),
        );
        let differ = film
            .pixels
            .iter()
            .zip(&empty.pixels)
            .filter(|(a, b)| a != b)
            .count();
        if differ == 0 {
            return Err("every pixel is the empty frame's: no flake shows".into());
        }
    }
    Ok(())
}

fn run(cases: &[Case]) {
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|c| {
            let t = std::time::Instant::now();
            let r = check(c);
            eprintln!("{}: {:.2} s", c.name, t.elapsed().as_secs_f64());
            r.err().map(|e| format!("{}: {e}", c.name))
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The smallest positive f32 (a denormal), as TOML writes it.
const TINY: &str = "1.4e-45";
/// The largest f32 below its maximum, as TOML writes it.
const HUGE: &str = "3.4e38";

#[test]
fn output_render_and_scene_keys_at_both_ends() {
    let mut cases = vec![
        case("seed 0", &[("scene", "seed = 0")]),
        case("seed max", &[("scene", "seed = 9223372036854775807")]),
        case("width 1", &[("output", "width = 1")]),
        case("height 1", &[("output", "height = 1")]),
        case("width 16384", &[("output", "width = 16384\nheight = 1")]),
        case("height 16384", &[("output", "width = 1\nheight = 16384")]),
        case("frames 1", &[("output", "frames = 1")]),
        case("frames 1e6", &[("output", "frames = 1000000")]).frame(999_999),
        case("fps 1000", &[("output", "fps = 1000\nframes = 1000000")]).frame(999_999),
        case("exposure 1e-6", &[("output", "exposure = 1e-6")]),
        case("exposure 1e6", &[("output", "exposure = 1e6")]),
        case("first_frame 1e9", &[("output", "first_frame = 1000000000")]),
        case(
            "spp 4096",
            &[
                ("render", "renderer = \"geometry\"\nspp = 4096"),
                ("output", "width = 8\nheight = 8"),
            ],
        ),
        case(
            "min_transmittance 0",
            &[("render", "min_transmittance = 0")],
        ),
        case(
            "min_transmittance 0.5",
            &[("render", "min_transmittance = 0.5")],
        ),
    ];
    // The fall paths at any time the shot reaches: frame 1 of an fps of 1.4e-45 is
    // 7e44 s, the last 7e50 s (the object has no velocity and stays in view; the
    // falling flakes keep filling the box).
    for (fps, frame) in [(TINY, 1), (TINY, 999_999), ("1e-12", 3), ("1e-6", 999_999)] {
        let mut c = case(
            &format!("fps {fps} frame {frame}"),
            &[("output", &format!("fps = {fps}\nframes = 1000000"))],
        );
        c = c.frame(frame);
        cases.push(c);
        // The falling flakes alone (no object): they must not vanish either.
        let mut c = case(
            &format!("fps {fps} frame {frame}, snow alone"),
            &[
                ("output", &format!("fps = {fps}\nframes = 1000000")),
                ("snow", "count = 3000"),
                ("[object]", "position = [0.0, 0.0, -1.0]"),
            ],
        );
        c = c.frame(frame);
        cases.push(c);
    }
    run(&cases);
}

#[test]
fn camera_keys_at_both_ends() {
    let far_object =
        |z: &str| format!("shape = \"helix\"\nposition = [0.0, 0.0, {z}]\nsize_mm = 10000");
    let cases = vec![
        case("up tiny", &[("camera", "up = [1e-23, 1e-23, 0]")]),
        case(
            "up denormal",
            &[("camera", &format!("up = [{TINY}, {TINY}, 0]"))],
        ),
        case(
            "up huge",
            &[("camera", &format!("up = [{HUGE}, {HUGE}, {HUGE}]"))],
        ),
        case(
            "up huge negative",
            &[("camera", &format!("up = [-{HUGE}, {HUGE}, 0]"))],
        ),
        case(
            "up 0.02 degrees from the view",
            &[("camera", "up = [0, 0.00035, 1]")],
        ),
        case(
            "target a denormal away",
            &[("camera", &format!("target = [0, 0, {TINY}]"))],
        ),
        case("target 1e9 away", &[("camera", "target = [0, 0, 1e9]")]),
        case(
            "target -1e9",
            &[(
                "camera",
                "position = [0, 0, 0]\ntarget = [-1e9, -1e9, -1e9]",
            )],
        )
        .no_flake_in_view(),
        case(
            "position 1e9",
            &[
                (
                    "camera",
                    "position = [1e9, 1e9, 1e9]\ntarget = [1e9, 1e9, -1e9]",
                ),
                ("snow", "count = 3000"),
            ],
        ),
        case(
            "position -1e9",
            &[
                (
                    "camera",
                    "position = [-1e9, -1e9, -1e9]\ntarget = [-1e9, -1e9, 1e9]",
                ),
                ("snow", "count = 3000"),
            ],
        ),
        case(
            "fov 0.01",
            &[
                ("camera", "fov_deg = 0.01\nfar = 100"),
                ("[object]", "position = [0.0, 0.0, 60.0]"),
            ],
        ),
        case(
            "fov 179",
            &[
                ("camera", "fov_deg = 179"),
                ("[object]", "position = [0.0, 0.0, 0.06]"),
                // Pixels of about 20 degrees: a flake on one pixel's rays shows.
                ("output", "width = 128\nheight = 640"),
            ],
        ),
        case("near denormal", &[("camera", &format!("near = {TINY}"))]),
        case(
            "near 999999.94",
            &[
                ("camera", "near = 999999.94\nfar = 1e7\nfov_deg = 0.01"),
                ("[object]", &far_object("2e6")),
            ],
        ),
        case("far 1e7", &[("camera", "far = 1e7")]),
        case(
            "far just above near",
            &[("camera", "near = 0.2\nfar = 0.3")],
        ),
    ];
    run(&cases);
}

#[test]
fn light_sky_and_shading_keys_at_both_ends() {
    let mut cases = vec![
        case(
            "sky black",
            &[("sky", "top = [0, 0, 0]\nbottom = [0, 0, 0]")],
        ),
        case(
            "sky 1e6",
            &[("sky", "top = [1e6, 1e6, 1e6]\nbottom = [1e6, 1e6, 1e6]")],
        ),
        case(
            "light direction tiny",
            &[("light", &format!("direction = [{TINY}, -{TINY}, 0]"))],
        ),
        case(
            "light direction huge",
            &[("light", &format!("direction = [{HUGE}, -{HUGE}, {HUGE}]"))],
        ),
        case("intensity 0", &[("light", "intensity = 0")]),
        case(
            "intensity 1e6 ambient 1e6",
            &[("light", "intensity = 1e6\nambient = 1e6")],
        ),
        case("ambient 0", &[("light", "ambient = 0")]),
        case(
            "occlusion rays 1",
            &[
                ("light", "ambient_occlusion = true\nocclusion_rays = 1"),
                ("render", "renderer = \"geometry\""),
            ],
        ),
        case(
            "occlusion rays 4096",
            &[
                ("light", "ambient_occlusion = true\nocclusion_rays = 4096"),
                ("render", "renderer = \"geometry\""),
                ("output", "width = 8\nheight = 8"),
                ("[object]", "position = [0.0, 0.0, 0.08]"),
            ],
        ),
        case("phong 0", &[("shading", "phong_exponent = 0")]),
        case("phong 1e4", &[("shading", "phong_exponent = 10000")]),
        case("gamma 0", &[("shading", "gamma = 0")]),
        case("gamma 1e9", &[("shading", "gamma = 1e9")]),
        case("albedo 0", &[("shading", "albedo = [0, 0, 0]")]),
        case(
            "everything bright at once",
            &[
                (
                    "shading",
                    "albedo = [1e6, 1e6, 1e6]\nc_iso = 100\nc_diffuse = 100\nc_specular = 100",
                ),
                ("light", "intensity = 1e6\nambient = 1e6"),
                ("sky", "top = [1e6, 1e6, 1e6]\nbottom = [1e6, 1e6, 1e6]"),
                ("output", "exposure = 1e6"),
            ],
        ),
    ];
    for key in ["c_iso", "c_diffuse", "c_specular"] {
        for v in ["0", "100"] {
            cases.push(Case {
                name: format!("{key} {v}"),
                edits: vec![("shading", format!("{key} = {v}"))],
                frame: 0,
                flakes: true,
            });
        }
    }
    for method in ["isotropic", "basic", "improved"] {
        cases.push(Case {
            name: format!("everything bright, {method}"),
            edits: vec![
                ("shading", "albedo = [1e6, 1e6, 1e6]\nc_iso = 100\nc_diffuse = 100\nc_specular = 100\ngamma = 1e9".into()),
                ("light", "intensity = 1e6\nambient = 1e6\nshadows = true".into()),
                ("texture", format!("method = \"{method}\"")),
                ("output", "exposure = 1e6".into()),
            ],
            frame: 0,
            flakes: true,
        });
    }
    run(&cases);
}

#[test]
fn snow_and_fall_keys_at_both_ends() {
    let mut cases = vec![
        case("density 0", &[("snow", "density = 0")]),
        case(
            "density 1e6",
            &[("snow", "density = 1e6"), ("camera", "far = 0.3")],
        ),
        case("count 0", &[("snow", "count = 0")]),
        case("prototypes 1", &[("snow", "prototypes = 1")]),
        case(
            "prototypes 256",
            &[("snow", "prototypes = 256"), ("texture", "resolution = 4")],
        ),
        case("size 0.1", &[("snow", "size_mm = [0.1, 0.1]")]),
        case("size 50", &[("snow", "size_mm = [50, 50]")]),
        case(
            "mix 1e6",
            &[(
                "snow",
                "mix = { dendrite = 1e6, plate = 1e6, aggregate = 1e6 }",
            )],
        ),
        case("mix plate only", &[("snow", "mix = { plate = 1 }")]),
        case(
            "arm width 0.01",
            &[
                ("snow.dendrite", "arm_width = 0.01"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "arm width 0.5",
            &[
                ("snow.dendrite", "arm_width = 0.5"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branches 0",
            &[
                ("snow.dendrite", "branches = [0, 0]"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branches 32",
            &[
                ("snow.dendrite", "branches = [32, 32]"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branch start and length tiny",
            &[
                (
                    "snow.dendrite",
                    &format!("branch_start = {TINY}\nbranch_length = {TINY}"),
                ),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branch start and length near 1",
            &[
                (
                    "snow.dendrite",
                    "branch_start = 0.99999994\nbranch_length = 0.99999994",
                ),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branch angle 10",
            &[
                ("snow.dendrite", "branch_angle_deg = 10"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "branch angle 90",
            &[
                ("snow.dendrite", "branch_angle_deg = 90"),
                ("snow", "mix = { dendrite = 1 }"),
            ],
        ),
        case(
            "plates 0",
            &[
                ("snow.plate", "sectored = 0\nrim = 0\nrim_height_mm = 0"),
                ("snow", "mix = { plate = 1 }"),
            ],
        ),
        case(
            "plates 1",
            &[
                ("snow.plate", "sectored = 1\nrim = 1\nrim_height_mm = 1"),
                ("snow", "mix = { plate = 1 }"),
            ],
        ),
        case(
            "crystals 2",
            &[
                ("snow.aggregate", "crystals = [2, 2]"),
                ("snow", "mix = { aggregate = 1 }"),
            ],
        ),
        case(
            "crystals 16",
            &[
                ("snow.aggregate", "crystals = [16, 16]"),
                ("snow", "mix = { aggregate = 1 }"),
            ],
        ),
    ];
    let fall = [
        ("wind", "[-100, -100, -100]"),
        ("wind", "[100, 100, 100]"),
        ("gust", "0"),
        ("gust", "50"),
        ("gust_period", TINY),
        ("gust_period", "10000"),
        ("sway", "0"),
        ("sway", "1"),
        ("sway_period", TINY),
        ("sway_period", "10000"),
        ("tumble_deg_per_s", "0"),
        ("tumble_deg_per_s", "3600"),
        ("speed_scale", TINY),
        ("speed_scale", "100"),
    ];
    for (key, v) in fall {
        for frame in [1, 3] {
            cases.push(Case {
                name: format!("fall.{key} {v} frame {frame}"),
                edits: vec![
                    ("fall", format!("{key} = {v}")),
                    ("snow", "count = 400".into()),
                ],
                frame,
                flakes: true,
            });
        }
    }
    run(&cases);
}

#[test]
fn texture_reduction_and_object_keys_at_both_ends() {
    let cases = vec![
        case("resolution 1", &[("texture", "resolution = 1")]),
        case(
            "resolution 512",
            &[
                ("texture", "resolution = 512\nmethod = \"improved\""),
                ("snow", "count = 0"),
            ],
        ),
        case(
            "orientations 1",
            &[("texture", "method = \"basic\"\norientations = 1")],
        ),
        case(
            "orientations 8192",
            &[
                (
                    "texture",
                    "method = \"basic\"\norientations = 8192\nresolution = 4",
                ),
                ("snow", "count = 0"),
            ],
        ),
        case(
            "merge angle 0",
            &[("texture", "method = \"improved\"\nmerge_angle_deg = 0")],
        ),
        case(
            "merge angle 45",
            &[("texture", "method = \"improved\"\nmerge_angle_deg = 45")],
        ),
        case("lod bias -16", &[("texture", "lod_bias = -16")]),
        case("lod bias 16", &[("texture", "lod_bias = 16")]),
        case("step 0.05", &[("texture", "step = 0.05")]),
        case("step 4", &[("texture", "step = 4")]),
        case("level 0", &[("texture", "level = 0")]),
        case("level coarsest", &[("texture", "level = 4")]),
        case("lod blend 1", &[("texture", "lod_blend = 1")]),
        case(
            "memory budget max",
            &[("texture", "memory_budget_mib = 1048576")],
        ),
        case(
            "max entries 0",
            &[
                ("texture", "method = \"improved\""),
                ("reduction", "max_entries = 0"),
            ],
        ),
        case(
            "max entries max",
            &[
                ("texture", "method = \"improved\""),
                ("reduction", "max_entries = 1048576"),
            ],
        ),
        case(
            "reduction 0",
            &[
                ("texture", "method = \"improved\""),
                ("reduction", "kept_fraction = 0\nc1 = 0\nc2 = 0"),
            ],
        ),
        case(
            "reduction 1",
            &[
                ("texture", "method = \"improved\""),
                ("reduction", "kept_fraction = 1\nc1 = 1\nc2 = 1\nc3 = 1"),
            ],
        ),
        case(
            "object at 1e7",
            &[
                (
                    "camera",
                    "position = [1e7, 1e7, 1e7]\ntarget = [1e7, 1e7, 0]",
                ),
                ("[object]", "position = [1e7, 1e7, 9999999.5]"),
            ],
        ),
        case(
            "object at -1e7",
            &[
                (
                    "camera",
                    "position = [-1e7, -1e7, -1e7]\ntarget = [-1e7, -1e7, 0]",
                ),
                ("[object]", "position = [-1e7, -1e7, -9999999.5]"),
            ],
        ),
        case(
            "object rotation -36000",
            &[("[object]", "rotation_deg = [-36000, -36000, -36000]")],
        ),
        case(
            "object rotation 36000",
            &[("[object]", "rotation_deg = [36000, 36000, 36000]")],
        ),
        case(
            "object velocity 1000",
            &[("[object]", "velocity = [1000, 1000, 1000]")],
        ),
        case(
            "object velocity -1000",
            &[("[object]", "velocity = [-1000, -1000, -1000]")],
        ),
        case(
            "object spin 36000",
            &[("[object]", "spin_deg_per_s = [36000, -36000, 36000]")],
        )
        .frame(3),
        case(
            "helix size 1e4",
            &[
                (
                    "[object]",
                    "shape = \"helix\"\nsize_mm = 10000\nposition = [0, 0, 40]",
                ),
                ("camera", "far = 100"),
            ],
        ),
        case(
            "helix size 0.001",
            &[
                ("[object]", "shape = \"helix\"\nsize_mm = 0.001"),
                ("snow", "count = 0"),
            ],
        ),
        case("object level 0", &[("[object]", "level = 0")]),
        case("object level coarsest", &[("[object]", "level = 4")]),
    ];
    run(&cases);
}

/// Values the issue found, outside the narrowed ranges: exit 2, one line naming the
/// key, nothing rendered.
#[test]
fn values_below_the_supported_range_are_refused_naming_the_key() {
    let dir = common::temp_dir("snowfall-extreme", "refused");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, BASE).unwrap();
    for (set, key) in [
        ("camera.fov_deg=1e-43", "camera.fov_deg"),
        ("camera.fov_deg=0.001", "camera.fov_deg"),
        ("output.exposure=1e-7", "output.exposure"),
        ("output.exposure=1.4e-45", "output.exposure"),
        ("sky.top=[1e7, 0, 0]", "sky.top"),
        ("shading.albedo=[3e38, 1, 1]", "shading.albedo"),
        ("snow.dendrite.arm_width=1e-3", "snow.dendrite.arm_width"),
        ("snow.mix.plate=1e7", "snow.mix.plate"),
        // Every entry lumped and the lumped area without density: no flake would show.
        ("reduction.c3=0", "reduction.c3"),
    ] {
        let out = dir.join("out");
        let run = common::snowfall(&[
            "render",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            set,
            "--set",
            "texture.method=\"improved\"",
            "--set",
            "reduction.kept_fraction=0",
        ]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{set}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{set}: {err}");
        assert!(
            err.contains(key) && !err.contains("panicked"),
            "{set}: {err}"
        );
        assert!(!out.exists(), "{set}: wrote {out:?}");
    }
}

/// `render` and `export` through the binary for the issue's cameras: exit 0, frames
/// written, and a `scene.json` without `null` (a NaN) anywhere.
#[test]
fn extreme_cameras_render_and_export_finite_numbers() {
    let dir = common::temp_dir("snowfall-extreme", "export");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, BASE).unwrap();
    for set in [
        "camera.up=[1e-23, 1e-23, 0]",
        "camera.up=[3e38, 3e38, 3e38]",
        "camera.up=[1.4e-45, 1.4e-45, 0]",
        "camera.target=[0, 0, 1.4e-45]",
        "camera.fov_deg=0.01",
        "output.fps=1.4e-45",
    ] {
        let out = dir.join("render");
        let _ = std::fs::remove_dir_all(&out);
        let run = common::snowfall(&[
            "render",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--frames",
            "1",
            "--set",
            set,
        ]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            run.status.success() && !err.contains("panicked"),
            "{set}: {err}"
        );
        assert!(
            common::files(&out).iter().any(|f| f.ends_with(".png")),
            "{set}"
        );
        let out = dir.join("export");
        let _ = std::fs::remove_dir_all(&out);
        let run = common::snowfall(&[
            "export",
            scene.to_str().unwrap(),
            "--frame",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--set",
            set,
        ]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            run.status.success() && !err.contains("panicked"),
            "{set}: {err}"
        );
        let json = std::fs::read_to_string(out.join("scene.json")).unwrap();
        assert!(
            !json.contains("null") && !json.contains("NaN"),
            "{set}: {json}"
        );
    }
}
