//! Issue 13, items 1 to 3: EXR frames (half and float, read back), frames over a
//! transparent background whose composite over a plate equals the frame rendered
//! over that plate as sky (every texture method and the geometry renderer), straight
//! alpha in PNG, the extra channels (`Z`, `snowfall.level`, `snowfall.coverage`), and
//! the same EXR read by Mitsuba 3's `Bitmap` when it is importable.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use snowfall::config::{Background, Channel, ExrPrecision, FrameFormat, SceneDesc};
use snowfall::film::{read_exr, Film};
use snowfall::output::encoding;
use snowfall::{render_one, Scene};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("snowfall-exr", name)
}

/// Frame 3 of `desc` with every extra channel, as the renderer leaves it.
fn film_of(desc: &SceneDesc) -> Film {
    let scene = Scene::new(desc).unwrap();
    render_one(&scene, 3)
}

/// `desc` set to write EXR in `precision` with every extra channel.
fn exr_desc(mut desc: SceneDesc, precision: ExrPrecision) -> SceneDesc {
    desc.output.format = FrameFormat::Exr;
    desc.output.exr_precision = precision;
    desc.output.channels = vec![Channel::Depth, Channel::Level, Channel::Coverage];
    desc
}

/// The channels of EXR `bytes` by name.
fn channels(bytes: &[u8]) -> (u32, u32, Vec<(String, Vec<f32>)>) {
    read_exr(bytes).expect("a readable EXR")
}

fn channel<'a>(chs: &'a [(String, Vec<f32>)], name: &str) -> &'a [f32] {
    &chs.iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no channel {name}"))
        .1
}

/// What an EXR of `film` must hold in each channel, at full float precision.
fn expected(film: &Film, exposure: f32) -> Vec<(&'static str, Vec<f32>)> {
    let n = film.pixels.len();
    let colour = |c: usize| film.pixels.iter().map(|p| p[c] * exposure).collect();
    vec![
        ("R", colour(0)),
        ("G", colour(1)),
        ("B", colour(2)),
        ("A", (0..n).map(|i| film.alpha(i)).collect()),
        ("Z", film.depth.clone()),
        (
            "snowfall.level",
            film.level.iter().map(|&l| l as f32).collect(),
        ),
        ("snowfall.coverage", film.coverage.clone()),
    ]
}

#[test]
fn an_exr_reads_back_as_the_film_exactly_in_float_and_to_half_precision() {
    for transparent in [false, true] {
        let mut base = common::small_with(&[("output", "exposure = 1.5")]);
        if transparent {
            base.output.background = Background::Transparent;
        }
        for precision in [ExrPrecision::Float, ExrPrecision::Half] {
            let desc = exr_desc(base.clone(), precision);
            let film = film_of(&desc);
            let (w, h, chs) = channels(&film.encode_exr(&encoding(&desc.output)).unwrap());
            assert_eq!((w, h), (64, 48));
            assert_eq!(chs.len(), 7);
            for (name, want) in expected(&film, 1.5) {
                let got = channel(&chs, name);
                let colour = ["R", "G", "B", "A"].contains(&name);
                for (i, (&g, &e)) in got.iter().zip(&want).enumerate() {
                    // Colour and alpha take the precision; the extras stay float.
                    let e = if colour && precision == ExrPrecision::Half {
                        exr::prelude::f16::from_f32(e).to_f32()
                    } else {
                        e
                    };
                    assert!(
                        g == e || (g.is_nan() && e.is_nan()),
                        "{precision:?} {name} pixel {i}: {g} read, {e} written"
                    );
                }
            }
            // The scene has flakes and sky: some pixels covered, some not.
            let coverage = channel(&chs, "snowfall.coverage");
            assert!(coverage.iter().any(|&c| c > 0.5) && coverage.contains(&0.0));
        }
    }
}

/// Max relative difference between `frame` composited over the constant plate
/// `plate` and `over_sky`, both read back from float EXRs.
fn composite_error(transparent: &[u8], over_sky: &[u8], plate: [f32; 3]) -> f64 {
    let (_, _, t) = channels(transparent);
    let (_, _, s) = channels(over_sky);
    let alpha = channel(&t, "A");
    let mut worst = 0.0f64;
    for (c, name) in ["R", "G", "B"].iter().enumerate() {
        let (rgb, sky) = (channel(&t, name), channel(&s, name));
        for i in 0..alpha.len() {
            let composite = rgb[i] as f64 + (1.0 - alpha[i] as f64) * plate[c] as f64;
            let want = sky[i] as f64;
            worst = worst.max((composite - want).abs() / want.abs().max(1e-6));
        }
    }
    worst
}

#[test]
fn a_transparent_frame_over_a_plate_equals_the_frame_over_that_plate_as_sky() {
    let plate = [0.3f32, 0.5, 0.8];
    let exposure = 1.5;
    let cases: &[(&str, &[(&str, &str)])] = &[
        ("isotropic", &[]),
        (
            "basic",
            &[("texture", "method = \"basic\"\norientations = 24")],
        ),
        ("improved", &[("texture", "method = \"improved\"")]),
        (
            "shadows",
            &[("light", "shadows = true"), ("shading", "gamma = 0.8")],
        ),
        (
            "geometry",
            &[("render", "renderer = \"geometry\"\nspp = 4")],
        ),
    ];
    for (name, edits) in cases {
        let mut edits = edits.to_vec();
        edits.push(("output", "exposure = 1.5"));
        let base = exr_desc(common::small_with(&edits), ExrPrecision::Float);
        let mut transparent = base.clone();
        transparent.output.background = Background::Transparent;
        let mut over_sky = base.clone();
        over_sky.sky.top = glam::Vec3::from_array(plate);
        over_sky.sky.bottom = glam::Vec3::from_array(plate);
        let t = film_of(&transparent)
            .encode_exr(&encoding(&transparent.output))
            .unwrap();
        let s = film_of(&over_sky)
            .encode_exr(&encoding(&over_sky.output))
            .unwrap();
        // In the file, the plate is seen through the exposure too.
        let plate_in_file = plate.map(|c| c * exposure);
        let err = composite_error(&t, &s, plate_in_file);
        eprintln!("{name}: composite over the plate vs sky, max relative error {err:.2e}");
        assert!(err <= 1e-3, "{name}: {err}");
        // And the flakes really are there: alpha is not 0 everywhere.
        let (_, _, chs) = channels(&t);
        assert!(channel(&chs, "A").iter().any(|&a| a > 0.5), "{name}");
    }
}

#[test]
fn a_png_with_alpha_stores_straight_colour() {
    let mut film = Film::new(3, 1);
    film.transparent = true;
    film.pixels = vec![
        glam::Vec3::splat(0.25), // half covered, straight 0.5
        glam::Vec3::ZERO,        // nothing
        glam::Vec3::splat(1.0),  // fully covered white
    ];
    film.coverage = vec![0.5, 0.0, 1.0];
    let dir = temp_dir("alpha");
    let mut desc = common::small_with(&[]);
    desc.output.background = Background::Transparent;
    let path = dir.join("a.png");
    film.write_frame(&path, &encoding(&desc.output)).unwrap();
    let img = image::open(&path).unwrap();
    assert_eq!(img.color(), image::ColorType::Rgba8);
    let img = img.to_rgba8();
    let straight_half = (snowfall::film::srgb_encode(0.5) * 255.0 + 0.5) as u8;
    assert_eq!(
        img.get_pixel(0, 0).0,
        [straight_half, straight_half, straight_half, 128]
    );
    assert_eq!(img.get_pixel(1, 0).0, [0, 0, 0, 0]);
    assert_eq!(img.get_pixel(2, 0).0, [255, 255, 255, 255]);
    desc.output.format = FrameFormat::Png16;
    film.write_frame(&path, &encoding(&desc.output)).unwrap();
    let img = image::open(&path).unwrap();
    assert_eq!(img.color(), image::ColorType::Rgba16);
    let px = img.to_rgba16().get_pixel(0, 0).0;
    let straight_half = (snowfall::film::srgb_encode(0.5) * 65535.0 + 0.5) as u16;
    assert_eq!(px, [straight_half, straight_half, straight_half, 32768]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn depth_and_level_name_the_flake_a_pixel_shows() {
    // One plate 5 cm in front of the camera, nothing else.
    let desc = exr_desc(
        common::scene(
            r#"
[output]
width = 48
height = 48
frames = 1
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 20
near = 0.01
far = 10
[snow]
count = 0
prototypes = 1
mix = { plate = 1 }
# Opaque enough that the plate's opacity passes 0.5 (at the default gamma 0.3 a
# plate seen face-on stays below it: depth is then +inf).
[shading]
gamma = 3.0
[[object]]
shape = "flake"
position = [0.0, 0.0, 0.05]
rotation_deg = [80, 0, 0]
level = 1
"#,
        ),
        ExrPrecision::Float,
    );
    for renderer in ["volume", "geometry"] {
        let mut desc = desc.clone();
        snowfall::cli::apply_render_flags(&mut desc, Some(renderer), Some("4")).unwrap();
        let scene = Scene::new(&desc).unwrap();
        let film = render_one(&scene, 0);
        let centre = 24 * 48 + 24;
        assert!(
            (film.depth[centre] - 0.05).abs() < 0.005,
            "{renderer}: depth {} at the centre",
            film.depth[centre]
        );
        assert!(film.coverage[centre] > 0.5, "{renderer}");
        // Level 1 in the volume; the geometry renderer reports the level the flake
        // would be drawn at, also 1.
        assert_eq!(film.level[centre], 1, "{renderer}");
        // A corner sees only sky.
        assert_eq!(film.depth[0], f32::INFINITY, "{renderer}");
        assert_eq!(film.level[0], -1, "{renderer}");
        assert_eq!(film.coverage[0], 0.0, "{renderer}");
    }
}

fn snowfall(args: &[&str]) -> Output {
    common::snowfall(args)
}

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Renders `SMALL` with `output` keys into `dir/out_name` with `flags`; returns the
/// folder and what the run printed on stderr (panics if it failed).
fn render_small(dir: &Path, output: &str, out_name: &str, flags: &[&str]) -> (PathBuf, String) {
    let config = write_config(dir, &common::edit(common::SMALL, &[("output", output)]));
    let out = dir.join(out_name);
    let mut args = vec![
        "render",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    let run = snowfall(&args);
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{err}");
    (out, err)
}

/// The channel names of the EXR at `path`, sorted.
fn names_in(path: &Path) -> Vec<String> {
    let (_, _, chs) = channels(&std::fs::read(path).unwrap());
    let mut names: Vec<String> = chs.into_iter().map(|(n, _)| n).collect();
    names.sort();
    names
}

#[test]
fn render_writes_exr_frames_that_resume_verifies() {
    let dir = temp_dir("render");
    // --format overrides the file's png16; no extra channel.
    let output = "background = \"transparent\"\nformat = \"png16\"\nchannels = []";
    let flags = ["--frames", "0..2", "--format", "exr", "--quiet"];
    let (out, _) = render_small(&dir, output, "out", &flags);
    let (w, h, _) = channels(&std::fs::read(out.join("frame_0001.exr")).unwrap());
    assert_eq!((w, h), (64, 48));
    assert_eq!(names_in(&out.join("frame_0001.exr")), ["A", "B", "G", "R"]);
    let flags = ["--frames", "0..3", "--format", "exr", "--resume"];
    let (_, err) = render_small(&dir, output, "out", &flags);
    assert!(err.contains("skipped 2 complete frame(s)"), "{err}");
    // The extra channels, named as compositors expect.
    let output = "format = \"exr\"\nexr_precision = \"float\"\nchannels = [\"depth\", \"level\"]";
    let (out, _) = render_small(&dir, output, "out2", &["--frames", "0", "--quiet"]);
    let path = out.join("frame_0000.exr");
    assert_eq!(names_in(&path), ["A", "B", "G", "R", "Z", "snowfall.level"]);
    let (_, _, chs) = channels(&std::fs::read(&path).unwrap());
    assert!(
        channel(&chs, "A").iter().all(|&a| a == 1.0),
        "opaque over the sky"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_formats_and_channels_are_input_errors_naming_the_key_or_flag() {
    let dir = temp_dir("bad");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let cases: &[(&str, &[&str], &str)] = &[
        ("[output]\nformat = \"tiff\"", &[], "output.format"),
        ("[output]\nchannels = [\"depth\"]", &[], "output.channels"),
        (
            "[output]\nformat = \"exr\"\nchannels = [\"depht\"]",
            &[],
            "output.channels",
        ),
        (
            "[output]\nformat = \"exr\"\nchannels = [\"level\", \"level\"]",
            &[],
            "output.channels",
        ),
        (
            "[output]\nexr_precision = \"double\"",
            &[],
            "output.exr_precision",
        ),
        ("[output]\nbackground = \"clear\"", &[], "output.background"),
        ("", &["--format", "jpeg"], "--format"),
        (
            "[output]\nformat = \"exr\"\nchannels = [\"depth\"]",
            &["--format", "png"],
            "--format",
        ),
    ];
    for (text, flags, named) in cases {
        let config = write_config(&dir, text);
        let mut args = vec!["render", config.to_str().unwrap(), "--out", o];
        args.extend_from_slice(flags);
        let run = snowfall(&args);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{text} {flags:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(named), "{text}: {err}");
        assert!(!out.exists(), "nothing written for {text}");
    }
    // `--format exr` is checked with the whole config: it makes channels that
    // `--set` adds valid (it is `output.format`, not a check after the file's).
    let config = write_config(&dir, "[output]\nframes = 1\nwidth = 8\nheight = 8");
    let run = snowfall(&[
        "render",
        config.to_str().unwrap(),
        "--out",
        o,
        "--quiet",
        "--format",
        "exr",
        "--set",
        "output.channels=[\"depth\"]",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(out.join("frame_0000.exr").is_file());
    std::fs::remove_dir_all(&out).unwrap();
    // An empty list is the default, and allowed.
    let config = write_config(
        &dir,
        "[output]\nchannels = []\nframes = 1\nwidth = 8\nheight = 8",
    );
    let run = snowfall(&["render", config.to_str().unwrap(), "--out", o, "--quiet"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mitsuba_reads_our_exr_as_we_wrote_it() {
    let importable = Command::new("python3")
        .args(["-c", "import mitsuba, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !importable {
        assert!(
            std::env::var_os("SNOWFALL_REQUIRE_MITSUBA").is_none(),
            "SNOWFALL_REQUIRE_MITSUBA is set but python3 cannot import mitsuba and numpy"
        );
        eprintln!("skipped: the Python packages mitsuba and numpy are not installed (pip install mitsuba numpy)");
        return;
    }
    let dir = temp_dir("mitsuba");
    for precision in [ExrPrecision::Float, ExrPrecision::Half] {
        let mut desc = exr_desc(common::small_with(&[]), precision);
        desc.output.background = Background::Transparent;
        let film = film_of(&desc);
        let bytes = film.encode_exr(&encoding(&desc.output)).unwrap();
        let path = dir.join(format!("{precision:?}.exr"));
        std::fs::write(&path, &bytes).unwrap();
        // Mitsuba's Bitmap (OpenEXR's own reader inside) prints every channel.
        let script = r#"
import sys, json
import mitsuba as mi, numpy as np
mi.set_variant('scalar_rgb')
b = mi.Bitmap(sys.argv[1])
s = b.struct_()
names = [s[i].name for i in range(b.channel_count())]
a = np.array(b, copy=False).astype(np.float64).reshape(b.height(), b.width(), len(names))
out = {'size': [b.width(), b.height()], 'channels': {}}
for i, n in enumerate(names):
    v = a[:, :, i].ravel()
    out['channels'][n] = [None if np.isinf(x) else float(x) for x in v]
print(json.dumps(out))
"#;
        let run = Command::new("python3")
            .args(["-c", script])
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let got: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        assert_eq!(got["size"], serde_json::json!([64, 48]));
        let (_, _, ours) = channels(&bytes);
        for (name, want) in &ours {
            let theirs = got["channels"][name.as_str()]
                .as_array()
                .unwrap_or_else(|| {
                    panic!(
                        "Mitsuba sees no channel {name}: {}",
                        got["channels"]
                            .as_object()
                            .unwrap()
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                });
            assert_eq!(theirs.len(), want.len());
            for (i, (t, &w)) in theirs.iter().zip(want).enumerate() {
                match t.as_f64() {
                    // A Bitmap has one sample type: a half file's float extras
                    // come out of Mitsuba as halves.
                    Some(t) => assert!(
                        t as f32 == w
                            || (precision == ExrPrecision::Half
                                && t as f32 == exr::prelude::f16::from_f32(w).to_f32()),
                        "{precision:?} {name} pixel {i}: Mitsuba {t}, ours {w}"
                    ),
                    None => assert!(w.is_infinite(), "{name} pixel {i}"),
                }
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
