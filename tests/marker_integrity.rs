//! Issue 16, class 9: the output folder's marker is JSON (every string quoted) and
//! lists only the scene's own frame names, so no file name can make it unreadable
//! or inject a field; a marker of the earlier line format counts as another
//! build's.

mod common;
mod hostile;

use std::path::Path;

use hostile::{ok, refused, setup};
use snowfall::output::Marker;

fn marker_text(dir: &Path) -> String {
    std::fs::read_to_string(dir.join(".snowfall-scene")).unwrap()
}

fn marker(dir: &Path) -> Marker {
    Marker::parse(&marker_text(dir)).expect("a readable marker")
}

/// The real frame files of `dir` (`frame_` and digits) and a hash of their bytes.
fn frames(dir: &Path) -> Vec<(String, u64)> {
    common::files(dir)
        .into_iter()
        .filter(|n| {
            n.strip_prefix("frame_")
                .and_then(|r| r.strip_suffix(".png"))
                .is_some_and(|d| d.bytes().all(|b| b.is_ascii_digit()))
        })
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap();
            (n, snowfall::output::fnv1a(&bytes))
        })
        .collect()
}

/// `cwd` with scene a (`scene.toml`) and scene b (another seed, `b.toml`).
fn two_scenes(name: &str) -> std::path::PathBuf {
    let cwd = setup("marker", name);
    let b = common::SMALL.replace("seed = 11", "seed = 12");
    std::fs::write(cwd.join("b.toml"), b).unwrap();
    cwd
}

#[test]
fn the_marker_is_json_with_every_string_quoted() {
    let cwd = two_scenes("json");
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "out",
            "--quiet",
        ],
    );
    let text = marker_text(&cwd.join("out"));
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert_eq!(v["snowfall_scene_marker"], 2);
    assert_eq!(v["name"], "small");
    assert!(v["hash"].is_string() && v["pattern"].is_string());
    assert!(v["untrusted"].as_array().unwrap().is_empty());
    assert!(v["shot"]["version"].is_string() && v["shot"]["methods"].is_array());
    assert!(text.ends_with("}\n"), "{text}");
}

#[test]
fn file_names_with_newlines_cannot_break_or_inject_into_the_marker() {
    let cwd = two_scenes("inject");
    let out = cwd.join("out");
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..3",
            "--out",
            "out",
            "--quiet",
        ],
    );
    // Names that the line format would have read as fields of their own.
    for name in [
        "frame_x\nhash = 0.png",
        "frame_0009.png\nuntrusted = x.png",
        "frame_1\nuntrusted =\n.png",
        "frame_\"quoted\"\n}.png",
        "frame_0004.png\n\"untrusted\": [],.png",
        "frame_abc.png",
    ] {
        std::fs::write(out.join(name), "not a frame").unwrap();
    }
    // b takes the folder over: a's frames 0..3 are untrusted, and only those.
    ok(
        &cwd,
        &[
            "render", "b.toml", "--frames", "0", "--out", "out", "--force", "--quiet",
        ],
    );
    let m = marker(&out);
    assert_eq!(
        m.untrusted.iter().map(String::as_str).collect::<Vec<_>>(),
        ["frame_0001.png", "frame_0002.png"],
        "{}",
        marker_text(&out)
    );
    // Later runs read the marker back: --resume re-renders a's frames, and the
    // folder ends byte for byte as a clean render of b.
    let e = ok(
        &cwd,
        &[
            "render", "b.toml", "--frames", "0..3", "--out", "out", "--resume",
        ],
    );
    assert!(
        e.contains("skipped 1 complete frame(s), re-rendered 2"),
        "{e}"
    );
    assert!(marker(&out).untrusted.is_empty());
    ok(
        &cwd,
        &[
            "render", "b.toml", "--frames", "0..3", "--out", "clean", "--quiet",
        ],
    );
    assert_eq!(frames(&out), frames(&cwd.join("clean")));
    // --force again, with the odd names still there: the marker stays readable.
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "out",
            "--force",
            "--quiet",
        ],
    );
    assert!(marker(&out).untrusted.iter().all(|n| !n.contains('\n')));
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..2",
            "--out",
            "out",
            "--resume",
            "--quiet",
        ],
    );
    let o = hostile::bin()
        .current_dir(&cwd)
        .args(["status", "out", "--json"])
        .output()
        .unwrap();
    assert!(
        matches!(o.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_marker_of_the_earlier_line_format_counts_as_another_builds() {
    let cwd = two_scenes("old");
    let out = cwd.join("out");
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..2",
            "--out",
            "out",
            "--quiet",
        ],
    );
    let m = marker(&out);
    let old = format!(
        "snowfall scene marker 1\nname = small\nhash = {:016x}\npattern = frame_NNNN.png\nuntrusted =\nfps = 12\n",
        m.hash
    );
    std::fs::write(out.join(".snowfall-scene"), &old).unwrap();
    for extra in [&[][..], &["--resume"][..]] {
        let mut args = vec!["render", "scene.toml", "--frames", "0..2", "--out", "out"];
        args.extend(extra);
        refused(&cwd, &args, 2, &["--out", "earlier snowfall", "--force"]);
    }
    refused(&cwd, &["status", "out"], 2, &["earlier snowfall"]);
    refused(&cwd, &["preview", "out"], 2, &["earlier snowfall"]);
    // --force takes it over: every frame there untrusted, so --resume redoes them.
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "2",
            "--out",
            "out",
            "--force",
            "--quiet",
        ],
    );
    assert_eq!(marker(&out).untrusted.len(), 2);
    let e = ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..3",
            "--out",
            "out",
            "--resume",
        ],
    );
    assert!(
        e.contains("skipped 1 complete frame(s), re-rendered 2"),
        "{e}"
    );
}

#[test]
fn a_damaged_or_foreign_marker_is_refused_on_one_line() {
    let cwd = two_scenes("damaged");
    let out = cwd.join("out");
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "out",
            "--quiet",
        ],
    );
    let good = marker_text(&out);
    for text in [
        good.replace(
            "\"snowfall_scene_marker\": 2",
            "\"snowfall_scene_marker\": 3",
        ),
        good.replace("\"fps\"", "\"extra\": 1, \"fps\""),
        good.replace("\"untrusted\": []", "\"untrusted\": \"frame_0000.png\""),
        "{}\n".to_string(),
        "not json at all\n".to_string(),
    ] {
        std::fs::write(out.join(".snowfall-scene"), &text).unwrap();
        refused(
            &cwd,
            &[
                "render",
                "scene.toml",
                "--frames",
                "0",
                "--out",
                "out",
                "--resume",
            ],
            2,
            &["--out", "not a scene marker", "--force"],
        );
        refused(&cwd, &["status", "out"], 2, &["not a scene marker"]);
    }
}
