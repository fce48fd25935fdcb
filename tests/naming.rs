//! Issue 13, item 4: frame names and numbers. `output.pattern` (`####` and `%04d`,
//! with a subfolder), `output.first_frame` (the file names and `--frames` speak in
//! frame numbers), and extending a shot: raising `output.frames` changes no frame's
//! bytes, keeps the folder this scene's, and `--resume` renders only the new frames.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("snowfall-naming", name)
}

/// Writes `SMALL` with `output` keys as `dir/NAME.toml`.
fn config(dir: &Path, name: &str, output: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, common::edit(common::SMALL, &[("output", output)])).unwrap();
    path
}

fn render(config: &Path, out: &Path, flags: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(flags)
        .output()
        .unwrap()
}

fn ok(run: &Output) -> String {
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{err}");
    err
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap();
                out.push(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

#[test]
fn a_pattern_with_a_subfolder_and_first_frame_names_the_frames_by_number() {
    let dir = temp_dir("pattern");
    let c = config(
        &dir,
        "vfx",
        "pattern = \"frames/snow.####.exr\"\nformat = \"exr\"\nfirst_frame = 1001",
    );
    let out = dir.join("out");
    let err = ok(&render(&c, &out, &["--frames", "1002..1004"]));
    assert!(err.contains("rendered 2 frame(s) 1002..1004"), "{err}");
    assert_eq!(
        files(&out),
        [
            ".snowfall-scene",
            "frames/snow.1002.exr",
            "frames/snow.1003.exr"
        ]
    );
    let marker = std::fs::read_to_string(out.join(".snowfall-scene")).unwrap();
    assert_eq!(
        snowfall::output::Marker::parse(&marker).unwrap().pattern,
        "frames/snow.####.exr",
        "{marker}"
    );
    // The numbers are the shot's: frame 1002 is index 1, the same pixels as frame 1
    // of the shot numbered from 0.
    let plain = config(&dir, "plain", "format = \"exr\"");
    let out0 = dir.join("out0");
    ok(&render(&plain, &out0, &["--frames", "1", "--quiet"]));
    assert_eq!(
        std::fs::read(out.join("frames/snow.1002.exr")).unwrap(),
        std::fs::read(out0.join("frame_0001.exr")).unwrap()
    );
    // --frames outside the numbers is an input error naming the flag.
    let run = render(&c, &out, &["--frames", "0..2"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(
        err.starts_with("error: --frames:") && err.contains("numbered 1001 to 1006"),
        "{err}"
    );
    // Temporary files a killed run left in the subfolder are cleared.
    std::fs::write(out.join("frames/.snow.1004.exr.partial"), b"half").unwrap();
    std::fs::write(out.join("frames/notes.txt"), b"mine").unwrap();
    let err = ok(&render(&c, &out, &["--frames", "1004"]));
    assert!(err.contains("removed 1 stale temporary file(s)"), "{err}");
    assert!(out.join("frames/notes.txt").exists(), "other files stay");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn printf_style_numbers_and_several_methods_name_the_frames() {
    let dir = temp_dir("printf");
    for (pattern, first, want) in [
        ("shot_%04d.png", 1, "shot_0003.png"),
        ("shot_%d.png", 0, "shot_2.png"),
        ("a/b/f%06d.png", 1001, "a/b/f001003.png"),
        ("snow.##.png", 98, "snow.100.png"),
    ] {
        let c = config(
            &dir,
            "p",
            &format!("pattern = {pattern:?}\nfirst_frame = {first}"),
        );
        let out = dir.join(format!("out-{first}"));
        let _ = std::fs::remove_dir_all(&out);
        let k = (first + 2).to_string();
        ok(&render(&c, &out, &["--frames", &k, "--quiet"]));
        assert_eq!(files(&out), [".snowfall-scene", want], "{pattern}");
    }
    // Several methods: the method's name before the extension.
    let c = config(&dir, "m", "pattern = \"snow.####.png\"");
    let text = common::edit(
        &std::fs::read_to_string(&c).unwrap(),
        &[("texture", "method = [\"isotropic\", \"basic\"]")],
    );
    std::fs::write(&c, text).unwrap();
    let out = dir.join("out-m");
    ok(&render(&c, &out, &["--frames", "0", "--quiet"]));
    assert_eq!(
        files(&out),
        [
            ".snowfall-scene",
            "snow.0000_basic.png",
            "snow.0000_isotropic.png"
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_patterns_are_one_line_input_errors_and_write_nothing() {
    let dir = temp_dir("bad");
    let out = dir.join("out");
    for (output, flags, why) in [
        ("pattern = \"snow.png\"", &[][..], "has no frame number"),
        ("pattern = \"snow.##.#.png\"", &[], "more than one run"),
        ("pattern = \"s.#.%04d.png\"", &[], "mixes"),
        ("pattern = \"/tmp/snow.#.png\"", &[], "absolute"),
        ("pattern = \"../snow.#.png\"", &[], "`..`"),
        ("pattern = \"fr#mes/snow.#.png\"", &[], "folder name"),
        ("pattern = \"snow #.png\"", &[], "whitespace"),
        ("pattern = \"snow.%4d.png\"", &[], "%0Nd"),
        ("pattern = \"snow.#.tiff\"", &[], ".png or .exr"),
        (
            "pattern = \"snow.#.exr\"",
            &[],
            "ends in .exr but the frames are png",
        ),
        ("pattern = \"snow.#.png\"", &["--format", "exr"], "--format"),
        ("first_frame = -1", &[], "output.first_frame"),
    ] {
        let c = config(&dir, "bad", output);
        let run = render(&c, &out, flags);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{output}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(why), "{output}: {err}");
        if flags.is_empty() {
            assert!(err.contains("output."), "{output}: {err}");
        }
        assert!(!out.exists(), "{output}: nothing written");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn extending_a_shot_keeps_its_frames_and_resume_renders_only_the_new_ones() {
    let dir = temp_dir("extend");
    let short = config(&dir, "short", "frames = 4");
    let long = config(&dir, "long", "frames = 6");
    let out = dir.join("out");
    ok(&render(&short, &out, &["--quiet"]));
    let before: Vec<Vec<u8>> = (0..4)
        .map(|k| std::fs::read(out.join(format!("frame_000{k}.png"))).unwrap())
        .collect();
    // The longer shot: the same scene for the folder; only frames 4 and 5 rendered.
    let err = ok(&render(&long, &out, &["--resume"]));
    assert!(err.contains("rendered 2 frame(s) 4..6"), "{err}");
    assert!(err.contains("skipped 4 complete frame(s)"), "{err}");
    for (k, bytes) in before.iter().enumerate() {
        let now = std::fs::read(out.join(format!("frame_000{k}.png"))).unwrap();
        assert!(&now == bytes, "frame {k} changed");
    }
    // Every frame is byte for byte what a fresh render of the longer shot writes.
    let fresh = dir.join("fresh");
    ok(&render(&long, &fresh, &["--quiet"]));
    for k in 0..6 {
        let name = format!("frame_000{k}.png");
        assert!(
            std::fs::read(out.join(&name)).unwrap() == std::fs::read(fresh.join(&name)).unwrap(),
            "{name}"
        );
    }
    // Anything else that changes the pixels is still another scene.
    let other = config(&dir, "other", "frames = 6\nexposure = 2.0");
    let run = render(&other, &out, &["--resume"]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("another scene"));
    std::fs::remove_dir_all(&dir).unwrap();
}
