//! Issue 16, class 2: no panic in study, select or the metrics when images have no
//! flake pixel. A study whose every image is empty (no flake in view in any frame)
//! runs to its end, gamma fit and level-of-detail tables included: the errors over
//! flake pixels have no value (empty fields in the CSVs, `-` and "no flake pixels"
//! in the report), never a PSNR of 150 dB, and a rerun keeps what it wrote.

mod common;

use std::path::Path;

use glam::Vec3;
use snowfall::metrics::{compare, psnr, Shot, PSNR_CAP};

const EMPTY_SCENE: &str = "[output]\nwidth = 24\nheight = 16\nframes = 3\n[snow]\ncount = 0\nprototypes = 1\n[texture]\nresolution = 4\nmethod = \"isotropic\"\n";

const STUDY: &str = r#"
[study]
scene = "scene.toml"
frames = "0..3"
repeats = 1
[reference]
spp = 2
[sweep]
gamma = [0.5, 2]
method = ["isotropic", "improved"]
geometry_spp = [1, 2]
[gamma]
range = [0.1, 10]
[lod]
blend = [0, 1]
"#;

fn column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| {
            // The label is quoted and holds no comma here.
            l.split(',').nth(i).unwrap().to_string()
        })
        .collect()
}

fn run(args: &[&str]) -> std::process::Output {
    let run = common::snowfall(args);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    run
}

#[test]
fn a_study_of_empty_images_runs_and_reports_no_value() {
    let dir = common::temp_dir("snowfall-noflakes", "study");
    std::fs::write(dir.join("scene.toml"), EMPTY_SCENE).unwrap();
    let study = dir.join("study.toml");
    std::fs::write(&study, STUDY).unwrap();
    let out = dir.join("out");
    let args = [
        "study",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let first = run(&args);
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    for name in [
        "rmse_flake",
        "psnr_flake",
        "rmse_flake_2x2",
        "rmse_flake_8x8",
    ] {
        let col = column(&csv, name);
        assert!(
            !col.is_empty() && col.iter().all(|v| v.is_empty()),
            "{name}: {col:?}"
        );
    }
    for v in column(&csv, "psnr") {
        let p: f64 = v.parse().unwrap();
        assert!(p.is_finite() && p < PSNR_CAP, "psnr {v}");
    }
    assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    let gamma = std::fs::read_to_string(out.join("gamma.csv")).unwrap();
    assert!(gamma.lines().count() > 1, "{gamma}");
    assert!(!gamma.contains("NaN") && !gamma.contains("inf"), "{gamma}");
    for name in ["best_rmse", "shared_rmse", "best_gamma"] {
        let col = column(&gamma, name);
        assert!(col.iter().all(|v| v.is_empty()), "{name}: {col:?}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("No flake pixels"), "{report}");
    for word in ["NaN", " inf", "150 dB"] {
        assert!(!report.contains(word), "{word} in the report:\n{report}");
    }
    let err = String::from_utf8_lossy(&first.stderr);
    assert!(err.contains("no flake pixels"), "{err}");
    // A rerun finds what it wrote and neither panics nor changes it.
    run(&args);
    assert_eq!(
        std::fs::read_to_string(out.join("points.csv")).unwrap(),
        csv
    );
    // `select` over such studies ends too.
    let select = dir.join("select.toml");
    std::fs::write(
        &select,
        "[select]\n[reference]\nspp = 2\n[sweep]\ngamma = [0.5, 2]\n[[scene]]\nscene = \"scene.toml\"\ntrain = \"0..2\"\ntest = \"2..3\"\n",
    )
    .unwrap();
    let sel_out = dir.join("sel");
    run(&[
        "select",
        select.to_str().unwrap(),
        "--out",
        sel_out.to_str().unwrap(),
    ]);
    let report = std::fs::read_to_string(sel_out.join("report.md")).unwrap();
    assert!(
        !report.contains("NaN") && !report.contains("150 dB"),
        "{report}"
    );
    let _ = Path::new("");
}

fn shot<'a>(p: &'a [Vec3], b: &'a [Vec3]) -> Shot<'a> {
    Shot {
        pixels: p,
        background: b,
        width: 2,
    }
}

#[test]
fn metrics_of_empty_and_non_finite_images_have_no_value() {
    let sky = vec![Vec3::splat(0.1); 4];
    // No flake pixel in the reference: no flake-pixel error, a finite whole-image one.
    let m = compare(shot(&sky, &sky), shot(&sky, &sky), 1.0);
    assert_eq!(m.flake_pixels, 0);
    assert!(m.rmse_flake.is_nan() && m.psnr_flake.is_nan(), "{m:?}");
    assert!(m.rmse_flake_box.iter().all(|v| v.is_nan()), "{m:?}");
    assert_eq!((m.rmse, m.psnr), (0.0, PSNR_CAP));
    // A NaN pixel: no error at all, never the 150 dB of identical images.
    let mut bad = sky.clone();
    bad[1] = Vec3::new(f32::NAN, 0.1, 0.1);
    let mut flake = sky.clone();
    flake[2] = Vec3::splat(0.8);
    for (image, reference) in [(&bad, &flake), (&flake, &bad), (&bad, &bad)] {
        let m = compare(shot(image, &sky), shot(reference, &sky), 1.0);
        assert!(m.rmse.is_nan() && m.psnr.is_nan(), "{m:?}");
        assert!(m.rmse_flake.is_nan() && m.psnr_flake.is_nan(), "{m:?}");
    }
    // An infinite pixel likewise.
    let mut inf = flake.clone();
    inf[0] = Vec3::splat(f32::INFINITY);
    let m = compare(shot(&inf, &sky), shot(&flake, &sky), 1.0);
    assert!(m.rmse.is_nan() && m.psnr.is_nan(), "{m:?}");
    // No pixel at all.
    let m = compare(shot(&[], &[]), shot(&[], &[]), 1.0);
    assert!(m.rmse.is_nan() && m.rmse_flake.is_nan(), "{m:?}");
    assert!(psnr(f64::NAN).is_nan() && psnr(f64::INFINITY).is_nan());
    assert_eq!(psnr(0.0), PSNR_CAP);
}
