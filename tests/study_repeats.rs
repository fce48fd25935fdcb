//! Issue 16, class 7: a study or selection axis that lists one value twice, whatever
//! its spelling, is refused: values are compared as the scene stores them (a number
//! of a float key as a 32-bit float, one-element arrays as their element, per-level
//! arrays without the repeats of their last value). Exit 2, one line naming the
//! axis and the two indices, nothing written, no panic.

mod common;

use std::path::Path;

const SCENE: &str = "[output]\nwidth = 16\nheight = 8\nframes = 2\n[snow]\ncount = 4\nprototypes = 1\n[texture]\nresolution = 4\n";

fn refused(dir: &Path, command: &str, file: &str, text: &str, key: &str, at: &str) {
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    let out = dir.join("out");
    let run = common::snowfall(&[
        command,
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{text}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{text}: {err}");
    assert!(
        err.contains(key) && err.contains(at) && err.contains("twice"),
        "{text}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "{text}: wrote {out:?}");
}

#[test]
fn study_axes_refuse_repeats_whatever_their_spelling() {
    let dir = common::temp_dir("snowfall-repeats", "study");
    std::fs::write(dir.join("scene.toml"), SCENE).unwrap();
    let head = "[study]\nscene = \"scene.toml\"\nframes = \"0..2\"\n[reference]\nspp = 2\n";
    for (sweep, key, at) in [
        ("geometry_spp = [4, 4]", "sweep.geometry_spp", "[0] and [1]"),
        (
            "geometry_spp = [1, 2, 8, 2]",
            "sweep.geometry_spp",
            "[1] and [3]",
        ),
        ("gamma = [0.1, 0.10000000001]", "sweep.gamma", "[0] and [1]"),
        ("gamma = [1, 1.0]", "sweep.gamma", "[0] and [1]"),
        ("gamma = [3, 2, 3.00000001]", "sweep.gamma", "[0] and [2]"),
        (
            "step = [0.25, 0.5, 0.250000001]",
            "sweep.step",
            "[0] and [2]",
        ),
        ("lod_bias = [0, -0.0]", "sweep.lod_bias", "[0] and [1]"),
        (
            "lod_blend = [0.5, 0.5000000001]",
            "sweep.lod_blend",
            "[0] and [1]",
        ),
        (
            "min_transmittance = [1e-3, 0.001]",
            "sweep.min_transmittance",
            "[0] and [1]",
        ),
        (
            "kept_fraction = [0.7, 0.70000000001]\nmethod = \"improved\"",
            "sweep.kept_fraction",
            "[0] and [1]",
        ),
        (
            "merge_angle_deg = [1, 1.0000000001]\nmethod = \"improved\"",
            "sweep.merge_angle_deg",
            "[0] and [1]",
        ),
        ("resolution = [4, 2, 4]", "sweep.resolution", "[0] and [2]"),
        ("level = [0, 0]", "sweep.level", "[0] and [1]"),
        (
            "method = [\"isotropic\", [\"isotropic\"]]",
            "sweep.method",
            "[0] and [1]",
        ),
        (
            "orientations = [6, [6, 6]]\nmethod = \"basic\"",
            "sweep.orientations",
            "[0] and [1]",
        ),
        (
            "max_entries = [[8, 4], [8, 4, 4]]\nmethod = \"improved\"",
            "sweep.max_entries",
            "[0] and [1]",
        ),
        (
            "calibration = [\"none\", \"none\"]",
            "sweep.calibration",
            "[0] and [1]",
        ),
        ("shadows = [false, false]", "sweep.shadows", "[0] and [1]"),
        ("splat = [true, false, true]", "sweep.splat", "[0] and [2]"),
    ] {
        refused(
            &dir,
            "study",
            "study.toml",
            &format!("{head}[sweep]\n{sweep}\n"),
            key,
            at,
        );
    }
    refused(
        &dir,
        "study",
        "study.toml",
        &format!("{head}[lod]\nblend = [0, 1, 1.00000001]\n"),
        "lod.blend",
        "[1] and [2]",
    );
}

#[test]
fn selection_axes_refuse_repeats_too() {
    let dir = common::temp_dir("snowfall-repeats", "select");
    std::fs::write(dir.join("scene.toml"), SCENE).unwrap();
    let head = "[select]\n[reference]\nspp = 2\n[[scene]]\nscene = \"scene.toml\"\ntrain = \"0..1\"\ntest = \"1..2\"\n";
    for (sweep, key, at) in [
        ("gamma = [0.1, 0.10000000001]", "sweep.gamma", "[0] and [1]"),
        ("geometry_spp = [4, 4]", "sweep.geometry_spp", "[0] and [1]"),
    ] {
        refused(
            &dir,
            "select",
            "select.toml",
            &format!("{head}[sweep]\n{sweep}\n"),
            key,
            at,
        );
    }
}
