//! Issue 15, item 6: the study's blur axes. A point of a study sweeping the shutter
//! is compared with the geometry reference of its own shutter (time sampled), never
//! with another shutter's: the references are made per shutter, recorded with it in
//! `references.csv`, and the error each point's row holds is its error against the
//! reference of its shutter, well below what the other shutter's reference would give.
//! A rerun keeps the points and reads the references back with their shutters.

mod common;

use std::path::PathBuf;

use snowfall::config::study::Point;
use snowfall::film::Film;
use snowfall::integrator::Integrator;
use snowfall::metrics::{compare, Shot};
use snowfall::render::{render_frame, render_frame_stream};
use snowfall::scene::{Frame, Scene};
use snowfall::study::REFERENCE_STREAM;

/// The frame the study renders.
const FRAME: u32 = 1;

const STUDY: &str = r#"
[study]
scene = "scene.toml"
frames = "1"
repeats = 1
[reference]
spp = 1024
[base]
output = { width = 32, height = 18 }
[sweep]
method = "isotropic"
shutter = [0, 0.5]
geometry_spp = 1024
"#;

/// The study's folder, its study file written (and its scene beside it).
fn write_study(name: &str) -> (PathBuf, PathBuf) {
    let dir = common::temp_dir("snowfall-study-blur", name);
    std::fs::write(dir.join("scene.toml"), common::TINY_STUDY_SCENE).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(&path, STUDY).unwrap();
    (dir, path)
}

/// The frame's film and its empty frame's, as the study renders a point (`stream`
/// 0) or its reference ([`REFERENCE_STREAM`]).
fn shot(desc: &snowfall::SceneDesc, stream: u64) -> (Film, Film) {
    let scene = Scene::new(desc).unwrap();
    let integrator = Integrator::for_scene(desc);
    let frame = scene.prepare_frame(FRAME);
    if stream == 0 {
        (
            render_frame(&scene, &frame, integrator),
            render_frame(&scene, &Frame::empty(FRAME), integrator),
        )
    } else {
        (
            render_frame_stream(&scene, &frame, integrator, stream, false).0,
            render_frame_stream(&scene, &Frame::empty(FRAME), integrator, stream, false).0,
        )
    }
}

/// The frame `f` (film, empty frame) as [`compare`] takes it.
fn as_shot(f: &(Film, Film)) -> Shot<'_> {
    Shot {
        pixels: &f.0.pixels,
        background: &f.1.pixels,
        width: f.0.width as usize,
    }
}

/// `rmse_flake` of `a` against the reference `r` (after `exposure`).
fn rmse_flake(a: &(Film, Film), r: &(Film, Film), exposure: f32) -> f64 {
    compare(as_shot(a), as_shot(r), exposure).rmse_flake
}

#[test]
fn each_point_is_compared_with_the_reference_of_its_shutter() {
    let (dir, path) = write_study("shutter");
    let out = dir.join("out");
    let run = || {
        let run = common::snowfall(&[
            "study",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
    };
    run();

    // Every point's shutter in the CSV: a texture and a geometry point per shutter.
    let (header, rows) = common::read_csv(&out.join("points.csv"));
    let col = |n: &str| common::column(&header, n);
    for axis in [
        "shutter",
        "aperture_f",
        "max_blur_samples",
        "blur_threshold",
        "blur_sample_factor",
        "blur_analytic",
    ] {
        col(axis);
    }
    let mut seen: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r[col("renderer")].clone(), r[col("shutter")].clone()))
        .collect();
    seen.sort();
    assert_eq!(
        seen,
        [
            ("geometry", "0"),
            ("geometry", "0.5"),
            ("volume", "0"),
            ("volume", "0.5")
        ]
        .map(|(a, b)| (a.to_string(), b.to_string())),
        "{rows:?}"
    );
    for r in &rows {
        let texture = r[col("renderer")] == "volume";
        assert_eq!(r[col("aperture_f")], "0");
        let own = [
            ("max_blur_samples", "16"),
            ("blur_threshold", "0.25"),
            ("blur_sample_factor", "3"),
            ("blur_analytic", "true"),
        ];
        for (axis, v) in own {
            assert_eq!(r[col(axis)], if texture { v } else { "-" }, "{axis}: {r:?}");
        }
    }

    // One reference per shutter, each recorded with its shutter.
    let (rheader, refs) = common::read_csv(&out.join("references.csv"));
    assert_eq!(
        rheader[..5],
        ["key", "shadows", "shutter", "aperture_f", "spp"]
    );
    let mut shutters: Vec<&str> = refs.iter().map(|r| r[2].as_str()).collect();
    shutters.sort();
    assert_eq!(shutters, ["0", "0.5"], "{refs:?}");
    assert_ne!(refs[0][0], refs[1][0], "one key for two references");

    // A rerun keeps every point and reads the references back with their shutters.
    run();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("0 measured in this run, 4 kept"),
        "{report}"
    );
    for s in ["0", "0.5"] {
        let row = format!("| shadows false, shutter {s}, aperture_f 0 | 1024 |");
        assert!(report.contains(&row), "no {row} in {report}");
    }
    assert_eq!(common::read_csv(&out.join("references.csv")).1, refs);

    // The references again, as the study renders them, and every point: each row's
    // error is its error against the reference of its own shutter.
    let study = snowfall::load_study(&path).unwrap();
    let points: Vec<Point> = study.points();
    let reference_of = |p: &Point| shot(&study.reference_desc(p).unwrap(), REFERENCE_STREAM);
    let still = points
        .iter()
        .find(|p| study.point_desc(p).unwrap().camera.shutter == 0.0)
        .unwrap();
    let open = points
        .iter()
        .find(|p| study.point_desc(p).unwrap().camera.shutter == 0.5)
        .unwrap();
    let (still_ref, open_ref) = (reference_of(still), reference_of(open));
    let exposure = study.point_desc(still).unwrap().output.exposure;
    let apart = rmse_flake(&open_ref, &still_ref, exposure);
    eprintln!("the 180 degree reference against the still one: rmse_flake {apart:.4e}");
    assert!(apart.is_finite() && apart > 0.0);
    let label_col = col("label");
    for p in &points {
        let desc = study.point_desc(p).unwrap();
        let label = format!("\"{}\"", study.label(p));
        let row = rows
            .iter()
            .find(|r| r[label_col] == label)
            .unwrap_or_else(|| panic!("no row {label}: {rows:?}"));
        let recorded: f64 = row[col("rmse_flake")].parse().unwrap();
        let image = shot(&desc, 0);
        let (own, other) = if desc.camera.shutter == 0.5 {
            (&open_ref, &still_ref)
        } else {
            (&still_ref, &open_ref)
        };
        let (against_own, against_other) = (
            rmse_flake(&image, own, exposure),
            rmse_flake(&image, other, exposure),
        );
        eprintln!("{label}: {recorded:.4e} recorded, {against_own:.4e} against its shutter's reference, {against_other:.4e} against the other's");
        assert!(
            (recorded - against_own).abs() <= 1e-3 * against_own,
            "{label}: {recorded} recorded, {against_own} against its own reference"
        );
        if desc.render.renderer == snowfall::config::Renderer::Geometry {
            // Geometry against the reference of its shutter: noise only.
            assert!(
                against_own < 0.5 * against_other && against_own < 0.5 * apart,
                "{label}: {against_own} against its own, {against_other} against the other"
            );
        }
    }
}
