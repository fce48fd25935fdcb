//! `snowfall study` end to end (a tiny study: CSV complete and finite, plots written
//! as PNG and SVG, images named from the points' labels, the report without a goal
//! line, a rerun keeps the finished points, bad study files exit 2 and write nothing)
//! and the texture renderer against the geometry reference.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use snowfall::config::{self, SceneDesc};
use snowfall::film::Film;
use snowfall::metrics::{compare, ImageMetrics, Shot};
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-study", name)
}

fn study(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .arg("study")
        .args(args)
        .output()
        .unwrap()
}

use common::TINY_STUDY_SCENE as TINY_SCENE;

const TINY_STUDY: &str = r#"
[study]
name = "tiny"
scene = "scene.toml"
frames = "0..3"
repeats = 1
[reference]
spp = 16
[sweep]
method = ["isotropic", "basic", "improved"]
orientations = [6, 24]
gamma = [1, 3]
geometry_spp = [1, 4]
[lod]
blend = [0, 1]
[gamma]
range = [0.2, 5]
"#;

fn write_tiny(dir: &Path) -> PathBuf {
    std::fs::write(dir.join("scene.toml"), TINY_SCENE).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(&path, TINY_STUDY).unwrap();
    path
}

#[test]
fn a_tiny_study_runs_end_to_end_and_resumes() {
    let dir = temp("tiny");
    let path = write_tiny(&dir);
    let out = dir.join("out");
    let run = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "rmse",
        "psnr",
        "rmse_flake",
        "rmse_flake_2x2",
        "rmse_flake_4x4",
        "rmse_flake_8x8",
        "bias",
        "flicker",
        "render_ms",
        "bytes",
    ] {
        assert!(header.contains(&col), "no column {col}: {header:?}");
    }
    let rows: Vec<&str> = lines.collect();
    // isotropic 2 gammas, basic 2 x 2, improved 2, geometry 2.
    assert_eq!(rows.len(), 2 + 4 + 2 + 2, "{csv}");
    for row in &rows {
        // Labels are quoted and hold no comma.
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(fields.len(), header.len(), "{row}");
        for (name, f) in header.iter().zip(&fields) {
            assert!(!f.is_empty(), "empty {name} in {row}");
            if let Ok(v) = f.parse::<f64>() {
                assert!(v.is_finite(), "{name} = {f} in {row}");
            }
            assert!(
                !["nan", "NaN", "inf", "-inf"].contains(f),
                "{name} = {f} in {row}"
            );
        }
    }
    for f in [
        "report.md",
        "error_vs_time.png",
        "error_vs_bytes.png",
        "compare.png",
        "lod.csv",
        "lod_light.png",
        "lod_levels.png",
        "gamma.csv",
    ] {
        let p = out.join(f);
        assert!(
            p.is_file() && p.metadata().unwrap().len() > 0,
            "{f} missing"
        );
    }
    // Every plot as PNG (decoding at its size) and SVG (whole, naming its axes).
    for (stem, titles) in [
        (
            "error_vs_time",
            &[
                "time per frame (ms, prepare + render)",
                "RMSE over flake pixels",
            ][..],
        ),
        (
            "error_vs_bytes",
            &["memory built", "RMSE over flake pixels"][..],
        ),
        (
            "error_vs_time_4x4",
            &["RMSE over flake pixels, 4 x 4 averaged"][..],
        ),
        (
            "error_vs_bytes_4x4",
            &["RMSE over flake pixels, 4 x 4 averaged"][..],
        ),
        (
            "lod_light",
            &["distance of the tracked flake (m)", "light ratio"][..],
        ),
        (
            "lod_levels",
            &[
                "distance of the tracked flake (m)",
                "RMSE over flake pixels",
            ][..],
        ),
    ] {
        let png = image::open(out.join(format!("{stem}.png")))
            .unwrap_or_else(|e| panic!("{stem}.png: {e}"));
        assert!(png.width() >= 480 && png.height() >= 320, "{stem}.png");
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.trim_start().starts_with("<svg"), "{stem}.svg");
        assert!(svg.trim_end().ends_with("</svg>"), "{stem}.svg");
        for t in titles {
            assert!(svg.contains(t), "{stem}.svg lacks {t:?}");
        }
    }
    // Each point's images are named from its label, not a hash.
    let label_col = header.iter().position(|h| *h == "label").unwrap();
    for row in &rows {
        let label = row.split(',').nth(label_col).unwrap().trim_matches('"');
        let stem: String = label
            .chars()
            .map(|c| match c {
                ' ' => '_',
                '=' | '/' => '-',
                c => c,
            })
            .collect();
        for dir in ["images", "heat"] {
            let p = out.join(dir).join(format!("{stem}.png"));
            assert!(p.is_file(), "no {}", p.display());
        }
    }
    for dir in ["images", "heat"] {
        for entry in std::fs::read_dir(out.join(dir)).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            let stem = name.trim_end_matches(".png");
            assert!(
                !(stem.len() == 16 && stem.chars().all(|c| c.is_ascii_hexdigit())),
                "{dir}/{name} is named by hash"
            );
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    // The report says what the study measured and found, and nothing about a goal.
    assert!(!report.contains("Goal"), "{report}");
    for scale in ["2 x 2", "4 x 4", "8 x 8"] {
        assert!(
            report.contains(&format!("Averaged over {scale} pixels")),
            "{report}"
        );
    }
    // Averaging can only lower an error: no point's block errors exceed its
    // per-pixel one.
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in &rows {
        let f: Vec<f64> = row
            .split(',')
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect();
        let pixel = f[col("rmse_flake")];
        for scale in ["rmse_flake_2x2", "rmse_flake_4x4", "rmse_flake_8x8"] {
            assert!(f[col(scale)] <= pixel * (1.0 + 1e-3), "{scale} in {row}");
        }
    }
    assert!(!report.contains("not met"), "{report}");
    for heading in [
        "## What this study measured",
        "## What it found",
        "## The Pareto front",
        "## Textures against supersampled geometry",
        "## Level-of-detail switching",
        "## Gamma",
    ] {
        assert!(report.contains(heading), "report lacks {heading}");
    }

    // A rerun keeps every point and writes the same rows.
    let again = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(again.status.success());
    let text = String::from_utf8_lossy(&again.stderr);
    assert!(text.contains("0 measured now, 10 kept"), "{text}");
    let csv2 = std::fs::read_to_string(out.join("points.csv")).unwrap();
    assert_eq!(csv, csv2);
}

#[test]
fn bad_study_files_exit_2_and_write_nothing() {
    let dir = temp("bad");
    std::fs::write(dir.join("scene.toml"), TINY_SCENE).unwrap();
    let cases: &[(&str, &str)] = &[
        ("[study]\nscene = \"missing.toml\"\n", "study.scene"),
        (
            "[study]\nscene = \"scene.toml\"\nframes = \"0..9\"\n",
            "study.frames",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[sweep]\nmethod = [\"isotropc\"]\n",
            "sweep.method[0]",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[sweep]\nresolution = [16, 24]\n",
            "texture.resolution",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[sweeps]\n",
            "did you mean `sweep`",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[reference]\nspp = 0\n",
            "reference.spp",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[reference]\nspp = \"lots\"\n",
            "reference.spp",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[reference]\nspp = 64\nmax_spp = 128\n",
            "reference.max_spp",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[gamma]\nrange = [2, 1]\n",
            "gamma.range",
        ),
        (
            "[study]\nscene = \"scene.toml\"\n[sweep]\ngamma = [1, 1.0]\n",
            "twice",
        ),
        (
            "[study]\nscene = \"scene.toml\"\nerrors = [\"rmse\"]\n",
            "study.errors",
        ),
        (
            "[study]\nscene = \"scene.toml\"\nerrors = [\"flicker\", \"flicker\"]\n",
            "study.errors",
        ),
        // Refused only when the scene is built (dense textures over the memory limit):
        // still before anything is written.
        (
            "[study]\nscene = \"scene.toml\"\n[base]\nsnow = { prototypes = 3 }\n[sweep]\nresolution = [16, 512]\n",
            "texture.resolution",
        ),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = dir.join(format!("out{i}"));
        let run = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(expect), "{text}: expected {expect:?} in {err}");
        assert!(!out.exists(), "{text}: output written");
    }
}

fn load(dir: &Path, text: &str) -> SceneDesc {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    config::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Renders frame 0 of `desc` and of the same scene with nothing in it.
fn shot(desc: &SceneDesc) -> (Film, Film) {
    let film = render_one(&Scene::new(desc).unwrap(), 0);
    let mut empty = desc.clone();
    empty.objects.clear();
    let bg = render_one(&Scene::new(&empty).unwrap(), 0);
    (film, bg)
}

fn against(a: &(Film, Film), r: &(Film, Film)) -> ImageMetrics {
    let s = |x: &(Film, Film)| (x.0.pixels.clone(), x.1.pixels.clone());
    let (ap, ab) = s(a);
    let (rp, rb) = s(r);
    compare(
        Shot {
            pixels: &ap,
            background: &ab,
            width: a.0.width as usize,
        },
        Shot {
            pixels: &rp,
            background: &rb,
            width: r.0.width as usize,
        },
        1.0,
    )
}

/// One dendrite at a moderate distance (about 11 pixels across, drawn at level 2 of
/// 64^3): the improved texture at 1 sample per pixel is within a stated error of the
/// 256-sample geometry reference, and closer to it than geometry at 1 sample.
#[test]
fn the_improved_texture_beats_one_sample_of_geometry_at_moderate_distance() {
    let dir = temp("moderate");
    let text = r#"
[output]
width = 48
height = 48
frames = 1
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 6
near = 0.05
far = 2.0
[light]
direction = [-0.3, -0.5, 0.8]
[shading]
gamma = 2.0
[snow]
count = 0
prototypes = 1
size_mm = [5.0, 5.0]
mix = { dendrite = 1.0 }
[texture]
method = "improved"
resolution = 64
lod_bias = 0
[[object]]
position = [0.0, 0.0, 0.2]
rotation_deg = [-60, 20, 0]
"#;
    let volume = load(&dir, text);
    let geometry = |spp: u32| {
        let mut d = volume.clone();
        d.render.renderer = config::Renderer::Geometry;
        d.render.spp = spp;
        d
    };
    let reference = shot(&geometry(256));
    let one = against(&shot(&geometry(1)), &reference);
    let scene = Scene::new(&volume).unwrap();
    let frame = scene.prepare(0, Default::default(), &mut Default::default());
    assert_eq!(frame.instances.len(), 1);
    let level = frame.instances[0].level;
    let texture = against(&shot(&volume), &reference);
    eprintln!(
        "level {level}: improved rmse {:.4e} (light ratio {:.3}), geometry 1 spp {:.4e} (light ratio {:.3}), flake pixels {}",
        texture.rmse_flake, texture.light_ratio, one.rmse_flake, one.light_ratio, texture.flake_pixels
    );
    assert!((1..=3).contains(&level), "level {level}");
    assert!(texture.flake_pixels > 50, "{texture:?}");
    // At the scene's gamma 2 (measured: rmse 0.052, light ratio 0.45; the volume
    // absorbs more of its own light than the opaque surface hides, see the gamma
    // study) and at gamma 0.5, near the best for this flake (measured: rmse 0.026,
    // light ratio 0.97). Geometry at 1 sample: rmse 0.093.
    assert!(texture.rmse_flake < 0.065, "{texture:?}");
    assert!(
        texture.rmse_flake < 0.7 * one.rmse_flake,
        "texture {texture:?} vs one sample {one:?}"
    );
    let mut thin = volume.clone();
    thin.shading.gamma = 0.5;
    let best = against(&shot(&thin), &reference);
    eprintln!(
        "gamma 0.5: rmse {:.4e}, light ratio {:.3}",
        best.rmse_flake, best.light_ratio
    );
    assert!(best.rmse_flake < 0.033, "{best:?}");
    assert!(
        best.rmse_flake < 0.4 * one.rmse_flake,
        "{best:?} vs {one:?}"
    );
    assert!((best.light_ratio - 1.0).abs() < 0.1, "{best:?}");
}

/// A study whose single-valued axes (here `shadows = true`, not the scene's default)
/// also set the scene of its LOD tables and gamma fit, and whose scene reads a mesh
/// relative to the scene file's folder, not the study's.
#[test]
fn single_valued_axes_set_the_base_and_paths_follow_the_scene() {
    let dir = temp("base");
    let scenes = dir.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    std::fs::write(
        scenes.join("tri.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let scene = format!(
        "{TINY_SCENE}[[object]]\nshape = \"obj\"\npath = \"tri.obj\"\nsize_mm = 4\nposition = [0.003, 0.0, 0.2]\n"
    );
    std::fs::write(scenes.join("scene.toml"), scene).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(
        &path,
        "[study]\nscene = \"scenes/scene.toml\"\nframes = \"0..2\"\nrepeats = 1\n[reference]\nspp = 4\n[sweep]\nmethod = \"improved\"\nshadows = true\ngeometry_spp = 1\n[lod]\nblend = 1\n[gamma]\nrange = [0.5, 2]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = study(&[
        path.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let lod = std::fs::read_to_string(out.join("lod.csv")).unwrap();
    // The unblended run is made even though [lod] lists only 1.
    assert!(lod.contains("\"auto, lod_blend 0\""), "{lod}");
    assert!(lod.contains("\"auto, lod_blend 1\""), "{lod}");
    assert!(out.join("gamma.csv").is_file());
}

/// The columns of `points.csv` by name, and its rows split.
fn read_points(out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    common::read_csv(&out.join("points.csv"))
}

/// `references.csv` rows as name -> value maps.
fn read_references(out: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let csv = std::fs::read_to_string(out.join("references.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

/// `reference.spp = "auto"` from 4 spp doubles until the reference's RMS standard
/// error over flake pixels is at most a quarter of the smallest error compared; the
/// report and the summary say that the bound holds, with the numbers; the error per
/// level bucket is in the CSV and a rerun keeps every point.
#[test]
fn the_reference_standard_error_is_below_its_bound() {
    let dir = temp("auto");
    std::fs::write(dir.join("scene.toml"), TINY_SCENE).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(
        &path,
        r#"
[study]
scene = "scene.toml"
frames = "0..2"
repeats = 1
errors = ["rmse_flake", "rmse_flake_far"]
[reference]
spp = "auto"
start_spp = 4
standard_error_fraction = 0.25
[sweep]
method = ["isotropic", "improved"]
geometry_spp = [1, 4]
"#,
    )
    .unwrap();
    let out = dir.join("out");
    let run = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let refs = read_references(&out);
    assert_eq!(refs.len(), 1, "{refs:?}");
    let spp: u32 = refs[0]["spp"].parse().unwrap();
    let se: f64 = refs[0]["rms_se"].parse().unwrap();
    let (header, rows) = read_points(&out);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let smallest = rows
        .iter()
        .map(|r| r[col("rmse_flake")].parse::<f64>().unwrap())
        .fold(f64::INFINITY, f64::min);
    eprintln!("reference {spp} spp: RMS standard error {se:.4e}, smallest error {smallest:.4e}");
    assert!(spp > 4 && spp.is_power_of_two(), "{refs:?}");
    assert!(se > 0.0 && se <= 0.25 * smallest, "{se} against {smallest}");
    // The summary and the report give the numbers and say the bound holds.
    assert!(stderr.contains(&format!("{spp} spp")), "{stderr}");
    assert!(stderr.contains(": holds"), "{stderr}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## The reference's own error"), "{report}");
    assert!(report.contains("| yes |"), "{report}");
    assert!(report.contains("## Errors per level bucket"), "{report}");
    // Every flake pixel's standard error is written.
    let per_pixel = std::fs::read_to_string(out.join("reference_error.csv")).unwrap();
    assert!(per_pixel.lines().count() > 10, "{per_pixel}");
    // The bucket errors: a number or `-` per bucket, the Pareto plot drawn for one.
    for row in &rows {
        for b in ["near", "mid", "far"] {
            let v = &row[col(&format!("rmse_flake_{b}"))];
            assert!(
                v == "-" || v.parse::<f64>().is_ok_and(f64::is_finite),
                "{b}: {v}"
            );
        }
    }
    assert!(rows.iter().any(|r| r[col("rmse_flake_far")] != "-"));
    assert!(out.join("error_vs_time_far.png").is_file());
    // A rerun starts from the spp reached and keeps every point.
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let again = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    let text = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{text}");
    assert!(text.contains("0 measured now, 4 kept"), "{text}");
    assert_eq!(
        csv,
        std::fs::read_to_string(out.join("points.csv")).unwrap()
    );
    assert_eq!(read_references(&out)[0]["spp"], spp.to_string());
}

/// The reference draws its samples from its own stream: a geometry point at the
/// reference's spp is not the reference (with shared streams its error would be 0),
/// and differs from it by about what two independent estimates do.
#[test]
fn the_reference_samples_are_independent_of_the_geometry_points() {
    let dir = temp("independent");
    std::fs::write(dir.join("scene.toml"), TINY_SCENE).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(
        &path,
        "[study]\nscene = \"scene.toml\"\nrepeats = 1\n[reference]\nspp = 16\n[sweep]\nmethod = \"improved\"\ngeometry_spp = 16\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = study(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (header, rows) = read_points(&out);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let geo = rows
        .iter()
        .find(|r| r[col("renderer")] == "geometry")
        .unwrap();
    let rmse: f64 = geo[col("rmse_flake")].parse().unwrap();
    let se: f64 = read_references(&out)[0]["rms_se"].parse().unwrap();
    eprintln!("geometry 16 spp against the 16-spp reference: {rmse:.4e}; reference SE {se:.4e}");
    // Two independent estimates of standard error at most `se` each differ by at
    // most about sqrt(2) se in RMS.
    assert!(rmse > 0.2 * se && rmse < 2.0 * se, "{rmse} against {se}");
}

/// The standard error estimated from the sample variance against the spread of two
/// references from independent streams (measured on this scene: the spread is 0.61
/// of the estimate, which is an upper one because the sampler stratifies each
/// pixel); stream 0 is the plain render's.
#[test]
fn the_standard_error_estimate_bounds_the_spread_of_independent_references() {
    use snowfall::integrator::Integrator;
    use snowfall::render::{render_frame, render_frame_stream};
    let dir = temp("spread");
    let mut desc = load(&dir, TINY_SCENE);
    desc.render.renderer = config::Renderer::Geometry;
    desc.render.spp = 64;
    let scene = Scene::new(&desc).unwrap();
    let frame = scene.prepare_frame(1);
    let integrator = Integrator::for_scene(&desc);
    let (a, var) = render_frame_stream(&scene, &frame, integrator, 1, true);
    let (b, none) = render_frame_stream(&scene, &frame, integrator, 2, false);
    let (plain, _) = render_frame_stream(&scene, &frame, integrator, 0, false);
    assert!(none.is_none());
    assert_eq!(
        plain.pixels,
        render_frame(&scene, &frame, integrator).pixels
    );
    assert_ne!(a.pixels, plain.pixels);
    let var = var.unwrap();
    let estimate: f64 = var.iter().map(|v| (v.x + v.y + v.z) as f64).sum();
    let spread: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = *p - *q;
            0.5 * (d * d).to_array().iter().map(|&c| c as f64).sum::<f64>()
        })
        .sum();
    let ratio = (spread / estimate).sqrt();
    eprintln!("spread of two independent references over the estimate: {ratio:.3}");
    assert!(estimate > 0.0);
    assert!((0.3..1.15).contains(&ratio), "{ratio}");
}

/// Runs a study of `scene` over frames 0..2 (reference at 4 spp, one geometry point,
/// isotropic textures) sweeping `sweep` (lines of `[sweep]`), in its own folder
/// `name`; its points.csv header and rows.
fn sweep_points(name: &str, scene: &str, sweep: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let dir = temp(name);
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(
        &path,
        format!("[study]\nscene = \"scene.toml\"\nframes = \"0..2\"\nrepeats = 1\n[reference]\nspp = 4\n[sweep]\nmethod = \"isotropic\"\n{sweep}geometry_spp = 1\n"),
    )
    .unwrap();
    let out = dir.join("out");
    let run = study(&[
        path.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    read_points(&out)
}

/// The speed-accuracy knobs of heavy snow are study axes: splatting and the
/// early-termination threshold each get their points, their CSV columns, and splatting
/// gives the error that tracing the same flakes gives.
#[test]
fn splat_and_min_transmittance_are_study_axes() {
    let (header, rows) = sweep_points(
        "splat-axes",
        TINY_SCENE,
        "splat = [true, false]\nmin_transmittance = [0, 0.3]\n",
    );
    let col = |name: &str| common::column(&header, name);
    let (splat, min_t, rmse) = (col("splat"), col("min_transmittance"), col("rmse_flake"));
    let texture: Vec<&Vec<String>> = rows.iter().filter(|r| r[splat] != "-").collect();
    assert_eq!(texture.len(), 4, "{rows:?}");
    let error = |s: &str, m: &str| -> f64 {
        let row = texture
            .iter()
            .find(|r| r[splat] == s && r[min_t] == m)
            .unwrap_or_else(|| panic!("no point splat {s} min_transmittance {m}: {texture:?}"));
        row[rmse].parse().unwrap()
    };
    for m in ["0", "0.3"] {
        let (a, b) = (error("true", m), error("false", m));
        assert!(a.is_finite() && b.is_finite());
        assert!(
            (a - b).abs() <= 0.02 * b + 1e-4,
            "min_transmittance {m}: splatted {a}, traced {b}"
        );
    }
}

/// The far medium is a study axis: each value gets its point and its CSV columns,
/// and on deep snow the medium's light against the geometry reference is the
/// explicit flakes' within 3 %.
#[test]
fn far_medium_is_a_study_axis() {
    let scene = "[output]\nwidth = 48\nheight = 27\nframes = 2\n[camera]\nposition = [0.0, 1.6, 0.0]\ntarget = [0.2, 1.65, 1.0]\nfov_deg = 24\nnear = 4.0\nfar = 12.0\n[snow]\ndensity = 146\nprototypes = 4\nsize_mm = [3.0, 9.0]\n[texture]\nresolution = 16\nmethod = \"isotropic\"\n";
    let (header, rows) = sweep_points(
        "far-medium-axis",
        scene,
        "far_medium = [true, false]\nfar_medium_flakes = 1\n",
    );
    let col = |name: &str| common::column(&header, name);
    let (medium, k, light) = (
        col("far_medium"),
        col("far_medium_flakes"),
        col("light_ratio"),
    );
    let texture: Vec<&Vec<String>> = rows.iter().filter(|r| r[medium] != "-").collect();
    assert_eq!(texture.len(), 2, "{rows:?}");
    let ratio = |m: &str| -> f64 {
        let row = texture.iter().find(|r| r[medium] == m).unwrap();
        assert_eq!(row[k], "1");
        row[light].parse().unwrap()
    };
    let (with, without) = (ratio("true"), ratio("false"));
    println!("light against the reference: medium {with:.4}, flakes {without:.4}");
    assert!((with / without - 1.0).abs() < 0.03, "{with} {without}");
}
