//! Tests of the scene file: defaults, a file with every key, and one broken input per
//! kind of mistake, each checked for its location and message.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::*;
use crate::error::ErrorKind;

fn file() -> PathBuf {
    PathBuf::from("configs/x.toml")
}

fn ok(text: &str) -> SceneDesc {
    match parse(text, &file()) {
        Ok(scene) => scene,
        Err(e) => panic!("unexpected error: {e}"),
    }
}

fn err(text: &str) -> Error {
    match parse(text, &file()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e,
    }
}

#[test]
fn empty_file_gives_the_defaults() {
    let s = ok("");
    assert_eq!(s.name, "x");
    assert_eq!(s.seed, 1);
    assert_eq!(
        (s.output.width, s.output.height, s.output.frames),
        (640, 360, 48)
    );
    assert_eq!(s.output.fps, 24.0);
    assert_eq!(s.output.view, ViewMode::Shaded);
    assert_eq!(s.render.renderer, Renderer::Volume);
    assert_eq!(s.render.spp, 1);
    assert_eq!(s.camera.position, Vec3::new(0.0, 1.5, 0.0));
    assert_eq!(s.camera.target, Vec3::new(0.0, 1.5, 1.0));
    assert_eq!(
        (s.camera.fov_deg, s.camera.near, s.camera.far),
        (40.0, 0.05, 10.0)
    );
    assert_eq!(s.sky.bottom, Vec3::new(0.06, 0.07, 0.10));
    let d = Vec3::new(-0.4, -1.0, 0.6);
    assert!((s.light.direction - d.normalize()).length() < 1e-6);
    assert!(!s.light.shadows);
    assert_eq!(s.shading.phong_exponent, 20.0);
    assert_eq!(s.snow.density, 400.0);
    assert_eq!(
        (s.snow.mix_dendrite, s.snow.mix_plate, s.snow.mix_aggregate),
        (0.4, 0.2, 0.4)
    );
    assert_eq!(s.snow.size_mm, (2.0, 6.0));
    assert_eq!(s.snow.dendrite.branches, (3, 6));
    assert_eq!(s.snow.aggregate.crystals, (2, 4));
    assert_eq!(s.fall.wind, Vec3::new(0.3, 0.0, 0.1));
    // Chosen out of sample (configs/defaults-study.toml, docs/studies.md).
    assert_eq!(s.texture.method, Method::Improved);
    assert_eq!(
        (s.texture.resolution, s.texture.lod_bias, s.texture.step),
        (64, -1.0, 0.5)
    );
    assert_eq!(s.shading.gamma, super::DEFAULT_GAMMA);
}

#[test]
fn reference_example_matches_the_defaults() {
    let doc = super::reference::markdown();
    let defaults = doc.find("## Every key at its default").unwrap_or(0);
    let start = doc[defaults..].find("```toml\n").map(|i| defaults + i + 8);
    let block = start.and_then(|s| doc[s..].find("```").map(|e| &doc[s..s + e]));
    let Some(block) = block else {
        panic!("the reference has no ```toml block");
    };
    let mut from_doc = ok(block);
    from_doc.name = "x".into();
    assert_eq!(from_doc, ok(""));
}

const FULL: &str = r#"
[scene]
name = "full-Scene_2"
seed = 99

[output]
width = 320
height = 200
frames = 10
fps = 30
exposure = 2.5
view = "level"

[render]
renderer = "geometry"
spp = 16

[camera]
position = [1, 2, 3]
target = [1, 2, 10]
up = [0, 0.5, 0]
fov_deg = 60.5
near = 0.1
far = 50

[sky]
top = [0.1, 0.2, 0.3]
bottom = [0.4, 0.5, 0.6]

[light]
direction = [0, -2, 0]
intensity = 3
ambient = 0.5
shadows = true

[shading]
c_iso = 0.2
c_diffuse = 0.7
c_specular = 0.4
phong_exponent = 10
gamma = 3.0
albedo = [0.9, 0.8, 0.7]

[snow]
density = 100.5
prototypes = 16
size_mm = [1, 3]
mix = { dendrite = 1, aggregate = 2 }

[snow.dendrite]
arm_width = 0.1
branches = [0, 32]
branch_start = 0.3
branch_length = 0.4
branch_angle_deg = 45

[snow.plate]
sectored = 0.5
rim = 1
rim_height_mm = 0.1

[snow.aggregate]
crystals = [3, 16]

[fall]
wind = [-1, 0, 2]
gust = 1
gust_period = 5
sway = 0.02
sway_period = 2
tumble_deg_per_s = 90
speed_scale = 0.5

[texture]
method = "isotropic"
resolution = 128
lod_bias = -1.5
step = 0.25
"#;

#[test]
fn full_file_sets_every_field() {
    let expected = SceneDesc {
        name: "full-Scene_2".into(),
        seed: 99,
        output: OutputDesc {
            width: 320,
            height: 200,
            frames: 10,
            fps: 30.0,
            exposure: 2.5,
            view: ViewMode::Level,
            format: FrameFormat::Png,
            exr_precision: ExrPrecision::Half,
            background: Background::Sky,
            channels: Vec::new(),
            pattern: None,
            first_frame: 0,
            preview: false,
        },
        camera: CameraDesc {
            position: Vec3::new(1.0, 2.0, 3.0),
            target: Vec3::new(1.0, 2.0, 10.0),
            up: Vec3::new(0.0, 0.5, 0.0),
            fov_deg: 60.5,
            near: 0.1,
            far: 50.0,
            shutter: 0.0,
            aperture_f: 0.0,
            focal_length_mm: 50.0,
            focus_distance: 7.0,
        },
        sky: SkyDesc {
            top: Vec3::new(0.1, 0.2, 0.3),
            bottom: Vec3::new(0.4, 0.5, 0.6),
        },
        light: LightDesc {
            direction: Vec3::new(0.0, -1.0, 0.0),
            intensity: 3.0,
            ambient: 0.5,
            shadows: true,
            shadow_method: ShadowMethod::Grid,
            ambient_occlusion: false,
            occlusion_rays: 16,
        },
        shading: ShadingDesc {
            c_iso: 0.2,
            c_diffuse: 0.7,
            c_specular: 0.4,
            phong_exponent: 10.0,
            gamma: 3.0,
            albedo: Vec3::new(0.9, 0.8, 0.7),
        },
        snow: SnowDesc {
            density: 100.5,
            count: None,
            prototypes: 16,
            mix_dendrite: 1.0,
            mix_plate: 0.0,
            mix_aggregate: 2.0,
            size_mm: (1.0, 3.0),
            dendrite: DendriteDesc {
                arm_width: 0.1,
                branches: (0, 32),
                branch_start: 0.3,
                branch_length: 0.4,
                branch_angle_deg: 45.0,
            },
            plate: PlateDesc {
                sectored: 0.5,
                rim: 1.0,
                rim_height_mm: 0.1,
            },
            aggregate: AggregateDesc { crystals: (3, 16) },
        },
        fall: FallDesc {
            wind: Vec3::new(-1.0, 0.0, 2.0),
            gust: 1.0,
            gust_period: 5.0,
            sway: 0.02,
            sway_period: 2.0,
            tumble_deg_per_s: 90.0,
            speed_scale: 0.5,
        },
        texture: TextureDesc {
            method: Method::Isotropic,
            methods: vec![Method::Isotropic],
            orientations: vec![24],
            interpolation: Interpolation::Normalised,
            storage: Storage::Float,
            merge_angle_deg: 0.25,
            reduction: ReductionDesc {
                max_entries: vec![32],
                kept_fraction: 1.0,
                c1: 0.5,
                c2: 0.5,
                c3: 0.5,
            },
            resolution: 128,
            lod_bias: -1.5,
            step: 0.25,
            level: None,
            lod_blend: 0.0,
            calibration: Calibration::None,
            memory_budget: 8 << 30,
        },
        render: RenderDesc {
            renderer: Renderer::Geometry,
            spp: 16,
            splat: true,
            min_transmittance: 1e-3,
            max_blur_samples: 16,
            blur_sample_factor: 3.0,
            blur_threshold: 0.25,
            blur_analytic: true,
            far_medium: true,
            far_medium_flakes: 2.0,
        },
        objects: vec![],
    };
    assert_eq!(ok(FULL), expected);
}

#[test]
fn mix_as_a_section_works_too() {
    let s = ok("[snow.mix]\nplate = 3\n");
    assert_eq!(
        (s.snow.mix_dendrite, s.snow.mix_plate, s.snow.mix_aggregate),
        (0.0, 3.0, 0.0)
    );
}

#[test]
fn default_name_is_a_safe_file_stem() {
    assert_eq!(
        parse("", Path::new("a/my scene.v2.toml"))
            .map(|s| s.name)
            .ok(),
        Some("my_scene_v2".into())
    );
    assert_eq!(
        parse("", Path::new("")).map(|s| s.name).ok(),
        Some("scene".into())
    );
}

#[test]
fn method_names_round_trip() {
    for (name, method) in METHODS {
        assert_eq!(method_name(*method), *name);
        let s = ok(&format!("[texture]\nmethod = {name:?}\n"));
        assert_eq!(s.texture.method, *method);
    }
}

#[test]
fn missing_file_names_the_path() {
    let path = Path::new("configs/does-not-exist.toml");
    let Err(e) = load(path) else {
        panic!("loaded a missing file");
    };
    assert_eq!(e.kind, ErrorKind::Input);
    assert_eq!(e.exit_code(), 2);
    assert_eq!(e.file.as_deref(), Some(path));
    assert_eq!(e.location, None);
    let shown = e.to_string();
    assert!(
        shown.starts_with("configs/does-not-exist.toml: cannot read scene file"),
        "{shown}"
    );
}

/// (input, location, part of the message)
const BROKEN: &[(&str, &str, &str)] = &[
    // syntax
    ("[camera]\nfov_deg = 40\nnear = \n", "line 3, column 8", "invalid TOML: invalid string; expected"),
    ("[a\n", "line 1, column 3", "invalid table header"),
    ("[output]\nwidth = 1\nwidth = 2\n", "line 3, column 1", "duplicate key"),
    // unknown keys and sections
    ("[camera]\nfovdeg = 40\n", "camera.fovdeg", "unknown key; did you mean `fov_deg`?"),
    ("[camera]\nzoom = 2\n", "camera.zoom", "valid keys: `position`, `target`, `up`, `fov_deg`, `near`, `far`"),
    ("[camrea]\nfov_deg = 40\n", "camrea", "unknown section; did you mean `camera`?"),
    ("[lights]\n", "lights", "unknown section; did you mean `light`?"),
    ("[postfx]\n", "postfx", "unknown section; valid sections: `scene`, `output`"),
    ("seed = 3\n", "seed", "unknown top-level key"),
    ("[snow.dendrit]\n", "snow.dendrit", "did you mean `dendrite`?"),
    ("[snow]\nmix = { dendrites = 1 }\n", "snow.mix.dendrites", "did you mean `dendrite`?"),
    // wrong type
    ("[output]\nwidth = \"640\"\n", "output.width", "expected an integer from 1 to 16384, found a string (\"640\")"),
    ("[output]\nwidth = 640.0\n", "output.width", "found a float (640.0)"),
    ("[render]\nrenderer = \"geometric\"\n", "render.renderer", "\"geometric\" is not a valid choice (did you mean \"geometry\"?)"),
    ("[render]\nrenderer = 2\n", "render.renderer", "expected one of \"volume\", \"geometry\""),
    ("[render]\nspp = 0\n", "render.spp", "0 is out of range; allowed: an integer from 1 to 4096"),
    ("[render]\nspp = 4097\n", "render.spp", "4097 is out of range"),
    ("[render]\nspp = 2.5\n", "render.spp", "found a float (2.5)"),
    ("[render]\nsamples = 4\n", "render.samples", "unknown key"),
    ("[output]\nview = 1\n", "output.view", "expected one of \"shaded\", \"level\", found an integer (1)"),
    ("[output]\nview = \"shadd\"\n", "output.view", "\"shadd\" is not a valid choice (did you mean \"shaded\"?)"),
    ("[texture]\nmethod = \"basik\"\n", "texture.method", "allowed: one of \"isotropic\", \"basic\", \"improved\", or an array of 1 to 3 of them"),
    ("[texture]\nmethod = [\"basic\", \"basic\"]\n", "texture.method", "lists \"basic\" twice"),
    ("[texture]\nmethod = []\n", "texture.method", "an array of 0 values"),
    ("[texture]\nresolution = 8\norientations = [6, 24, 96, 384, 1536]\n", "texture.orientations", "an array of 5 values; allowed: an integer from 1 to 8192, or an array of 1 to 4 of them"),
    ("[texture]\norientations = [6, 0]\n", "texture.orientations", "[1] = 0 is out of range"),
    ("[texture]\ninterpolation = \"normalized\"\n", "texture.interpolation", "did you mean \"normalised\"?"),
    ("[reduction]\nkept_fraction = 1.5\n", "reduction.kept_fraction", "out of range"),
    ("[reduction]\nc4 = 1\n", "reduction.c4", "did you mean"),
    ("[texture]\nresolution = 4\n[reduction]\nmax_entries = [1, 2, 3, 4]\n", "reduction.max_entries", "an array of 4 values; allowed: an integer from 0 to 1048576, or an array of 1 to 3 of them"),
    ("[[object]]\nlevel = 7\n", "object[0].level", "7 is out of range; allowed: an integer from 0 to 6"),
    ("[light]\nshadows = 1\n", "light.shadows", "expected true or false, found an integer (1)"),
    ("[light]\nambient_occlusion = \"yes\"\n", "light.ambient_occlusion", "expected true or false, found a string"),
    ("[light]\nocclusion_rays = 0\n", "light.occlusion_rays", "0 is out of range; allowed: an integer from 1 to 4096"),
    ("camera = 3\n", "camera", "expected a table, found an integer (3)"),
    ("[camera]\nup = \"y\"\n", "camera.up", "found a string (\"y\")"),
    ("[camera]\nposition = [0, \"a\", 0]\n", "camera.position", "found y = a string (\"a\")"),
    ("[scene]\nname = \"my scene\"\n", "scene.name", "\"my scene\" contains ' '"),
    ("[scene]\nname = \"\"\n", "scene.name", "\"\" is empty"),
    ("[scene]\nseed = -1\n", "scene.seed", "-1 is out of range; allowed: an integer >= 0"),
    // out of range
    ("[camera]\nshutter = 1.5\n", "camera.shutter", "1.5 is out of range; allowed: a fraction of the frame interval in [0, 1]"),
    ("[camera]\naperture_f = 0.3\n", "camera.aperture_f", "0.3 is out of range; allowed: 0 (the pinhole) or an f-number in [0.5, 10000]"),
    ("[camera]\naperture_f = -2\n", "camera.aperture_f", "-2 is out of range; allowed: an f-number in [0, 10000]"),
    ("[camera]\nfocus_distance = 0\n", "camera.focus_distance", "0 is out of range; allowed: a number of metres in [0.001, 1e7]"),
    ("[camera]\nfocal_length_mm = 0.5\n", "camera.focal_length_mm", "0.5 is out of range; allowed: a number of millimetres in [1, 10000]"),
    ("[render]\nmax_blur_samples = 0\n", "render.max_blur_samples", "0 is out of range; allowed: an integer from 1 to 1024"),
    ("[render]\nblur_sample_factor = 0\n", "render.blur_sample_factor", "0 is out of range"),
    ("[render]\nblur_analytic = 1\n", "render.blur_analytic", "true or false"),
    ("[render]\nfar_medium = \"yes\"\n", "render.far_medium", "true or false"),
    ("[render]\nfar_medium_flakes = 0\n", "render.far_medium_flakes", "0 is out of range; allowed: a number of flakes per pixel in [0.01, 1e6]"),
    ("[render]\nfar_medium_flakes = -1\n", "render.far_medium_flakes", "-1 is out of range"),
    ("[render]\nfar_mediun = true\n", "render.far_mediun", "did you mean `far_medium`?"),
    ("[snow]\ncount = 10\ndensity = 5\n", "snow.count", "both density and count are given"),
    ("[snow]\ncount = -3\n", "snow.count", "-3 is out of range"),
    ("[snow]\ncoutn = 5\n", "snow.coutn", "did you mean `count`?"),
    ("[snow]\ndensity = -1\n", "snow.density", "-1 is out of range; allowed: a number of flakes per cubic metre in [0, 1e6]"),
    ("[texture]\nresolution = 0\n", "texture.resolution", "0 is out of range; allowed: a power of two from 1 to 512"),
    ("[texture]\nresolution = 48\n", "texture.resolution", "48 is not a power of two"),
    ("[camera]\nfov_deg = 180\n", "camera.fov_deg", "180 is out of range; allowed: a number of degrees in [0.01, 179]"),
    ("[camera]\nfov_deg = 0\n", "camera.fov_deg", "0 is out of range; allowed: a number of degrees in [0.01, 179]"),
    ("[camera]\nnear = 1e-50\n", "camera.near", "1e-50 rounds to 0 as a 32-bit float"),
    ("[fall]\nwind = [0, 0, 101]\n", "fall.wind", "z = 101 is out of range; allowed: an array [x, y, z], each a number of metres per second in [-100, 100]"),
    ("[snow]\nmix = { plate = -1 }\n", "snow.mix.plate", "-1 is out of range; allowed: a number in [0, 1e6]"),
    ("[snow]\nmix = { plate = 1e39 }\n", "snow.mix.plate", "1e39 is too large for a 32-bit float"),
    ("[snow.plate]\nrim = 2\n", "snow.plate.rim", "2 is out of range; allowed: a probability in [0, 1]"),
    ("[snow.dendrite]\nbranch_start = 1.0\n", "snow.dendrite.branch_start", "1.0 is out of range; allowed: a fraction of the radius in (0, 1)"),
    // not finite
    ("[output]\nfps = nan\n", "output.fps", "nan is not a finite number"),
    ("[sky]\ntop = [0, inf, 0]\n", "sky.top", "g = inf is not a finite number"),
    ("[camera]\nposition = [-inf, 0, 0]\n", "camera.position", "x = -inf is not a finite number"),
    // array length
    ("[camera]\nposition = [0, 1]\n", "camera.position", "expected an array [x, y, z], each a number of metres in [-1e9, 1e9], found an array of 2 elements"),
    ("[snow]\nsize_mm = [2]\n", "snow.size_mm", "found an array of 1 element"),
    ("[snow]\nsize_mm = []\n", "snow.size_mm", "found an array of 0 elements"),
    // relations between keys
    ("[camera]\nup = [0, 0, 2]\n", "camera.up", "[0, 0, 2] is parallel to the view direction [0, 0, 1]"),
    ("[camera]\nup = [0, 0, -1]\n", "camera.up", "is parallel to the view direction"),
    ("[camera]\nup = [0, 0, 0]\n", "camera.up", "[0, 0, 0] has no direction"),
    ("[camera]\ntarget = [0, 1.5, 0]\n", "camera.target", "[0, 1.5, 0] equals camera.position"),
    ("[camera]\nposition = [0, 1.5, 1]\ntargt = [0, 0, 0]\n", "camera.targt", "did you mean `target`?"),
    ("[camera]\nnear = 10\nfar = 10\n", "camera.far", "10 is not greater than camera.near = 10"),
    ("[light]\ndirection = [0, 0, 0]\n", "light.direction", "[0, 0, 0] has no direction"),
    ("[snow]\nsize_mm = [6, 2]\n", "snow.size_mm", "min = 6 is greater than max = 2; allowed: an array [min, max], each a number of millimetres in [0.1, 50], with min <= max"),
    ("[snow.dendrite]\nbranches = [5, 4]\n", "snow.dendrite.branches", "lo = 5 is greater than hi = 4"),
    ("[snow.aggregate]\ncrystals = [1, 4]\n", "snow.aggregate.crystals", "lo = 1 is out of range; allowed: an array [lo, hi], each an integer from 2 to 16"),
    ("[snow]\nmix = { dendrite = 0, plate = 0.0 }\n", "snow.mix", "all weights are 0"),
    ("[snow.mix]\n", "snow.mix", "all weights are 0"),
];

#[test]
fn broken_inputs_name_key_value_and_allowed() {
    for (text, location, part) in BROKEN {
        let e = err(text);
        let shown = e.to_string();
        assert_eq!(e.kind, ErrorKind::Input, "{shown}");
        assert_eq!(e.file.as_deref(), Some(file().as_path()), "{shown}");
        assert_eq!(
            e.location.as_deref(),
            Some(*location),
            "{text:?} gave {shown}"
        );
        assert!(
            e.message.contains(part),
            "{text:?} gave {shown}\nwanted {part:?}"
        );
        assert!(!shown.contains('\n'), "more than one line: {shown}");
        assert!(
            shown.starts_with(&format!("configs/x.toml: {location}: ")),
            "{shown}"
        );
    }
}

/// `cargo test --lib config::tests::print -- --nocapture` shows every message.
#[test]
fn print_every_broken_input() {
    for (text, _, _) in BROKEN {
        println!("{}", err(text));
    }
}

#[test]
fn every_shipped_config_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "toml") {
            // Study files (`[study]`) load as studies, with every point's scene, and
            // selection files (`[select]`) as selections.
            let text = std::fs::read_to_string(&path).unwrap();
            let result = if text.lines().any(|l| l.trim() == "[study]") {
                super::study::load_study(&path).map(|_| ())
            } else if text.lines().any(|l| l.trim() == "[select]") {
                super::select::load_select(&path).map(|_| ())
            } else {
                load(&path).map(|_| ())
            };
            if let Err(e) = result {
                panic!("{e}");
            }
        }
    }
}

#[test]
fn per_level_counts_take_one_value_or_one_per_level() {
    let s = ok("[texture]\nresolution = 16\norientations = [6, 24, 96]\n[reduction]\nmax_entries = [2, 8]\n");
    let t = &s.texture;
    assert_eq!(
        (0..5).map(|l| t.orientations_at(l)).collect::<Vec<_>>(),
        [6, 24, 96, 96, 96]
    );
    assert_eq!(
        (0..5)
            .map(|l| t.reduction.max_entries_at(l))
            .collect::<Vec<_>>(),
        [2, 8, 8, 8, 8]
    );
    assert_eq!(t.reduction.for_level(3).max_entries, [8]);
    let s = ok("[texture]\nmethod = [\"improved\", \"basic\"]\n");
    assert_eq!(s.texture.method, Method::Improved);
    assert_eq!(s.texture.methods, [Method::Improved, Method::Basic]);
}
