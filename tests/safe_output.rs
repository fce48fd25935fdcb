//! Safe output (issue 5, item 5): a folder holding another scene's frames needs
//! `--force`; `--resume` skips verified frames and redoes truncated or corrupt ones; a
//! killed run leaves only complete frames and its stale temporary files are removed.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
}

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-safe", name)
}

/// Writes `text` as `dir/name` and returns its path.
fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `render CONFIG --out OUT EXTRA...` and returns its output, whatever the exit.
fn run(config: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `run` that must succeed; returns stderr (the summary unless `--quiet`).
fn render(config: &Path, out: &Path, extra: &[&str]) -> String {
    let o = run(config, out, extra);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "render failed: {stderr}");
    stderr
}

/// Every file of `dir` with its bytes.
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    common::files(dir)
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap();
            (n, bytes)
        })
        .collect()
}

/// The `frame_*.png` files of `dir` with their bytes.
fn frames(dir: &Path) -> Vec<(String, Vec<u8>)> {
    contents(dir)
        .into_iter()
        .filter(|(n, _)| n.starts_with("frame_") && n.ends_with(".png"))
        .collect()
}

fn marker(dir: &Path) -> String {
    std::fs::read_to_string(dir.join(".snowfall-scene")).unwrap()
}

/// The marker of `dir`, parsed (format 2, JSON).
fn parsed(dir: &Path) -> snowfall::output::Marker {
    snowfall::output::Marker::parse(&marker(dir)).expect("a marker")
}

/// `SMALL` and the same scene with another seed (another scene's frames).
fn two_scenes(dir: &Path) -> (PathBuf, PathBuf) {
    let a = write_config(dir, "a.toml", common::SMALL);
    let b = write_config(
        dir,
        "b.toml",
        &common::SMALL.replace("seed = 11", "seed = 12"),
    );
    (a, b)
}

fn assert_refused(o: &Output, out: &Path) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    for part in ["--out", &out.display().to_string(), "--force"] {
        assert!(stderr.contains(part), "message lacks '{part}': {stderr}");
    }
}

#[test]
fn another_scenes_folder_is_refused_and_nothing_is_written() {
    let dir = temp("refuse");
    let (a, b) = two_scenes(&dir);
    let out = dir.join("out");
    render(&a, &out, &["--frames", "0..2", "--quiet"]);
    assert_eq!(parsed(&out).name, "small");
    assert_eq!(parsed(&out).pattern, "frame_NNNN.png");
    let before = contents(&out);
    // A marker of another scene, with or without --resume.
    for extra in [&[][..], &["--resume"][..], &["--frames", "3"][..]] {
        let o = run(&b, &out, extra);
        assert_refused(&o, &out);
        assert!(String::from_utf8_lossy(&o.stderr).contains("another scene"));
        assert_eq!(contents(&out), before, "nothing written for {extra:?}");
    }
    // The same scene's folder is fine, --frames, --threads and --quiet aside.
    render(&a, &out, &["--frames", "2..3", "--threads", "1", "--quiet"]);
    assert_eq!(frames(&out).len(), 3);
    // Frames and no marker: someone else's.
    let bare = dir.join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(out.join("frame_0000.png"), bare.join("frame_0000.png")).unwrap();
    let o = run(&a, &bare, &["--quiet"]);
    assert_refused(&o, &bare);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no .snowfall-scene marker"));
    assert_eq!(common::files(&bare), ["frame_0000.png"]);
    // Another frame count is the same scene (issue 13: extending a shot changes no
    // pixel, tests/naming.rs), unless the default names take a fifth digit.
    let longer = write_config(
        &dir,
        "longer.toml",
        &common::SMALL.replace("frames = 6", "frames = 10001"),
    );
    assert_refused(&run(&longer, &out, &["--quiet"]), &out);
    // An empty folder, or one holding other files only, is fine.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "mine").unwrap();
    render(&a, &empty, &["--frames", "0", "--quiet"]);
    assert_eq!(
        common::files(&empty),
        [".snowfall-scene", "frame_0000.png", "notes.txt"]
    );
}

#[test]
fn force_renders_anyway_deletes_nothing_and_resume_then_redoes_the_old_frames() {
    let dir = temp("force");
    let (a, b) = two_scenes(&dir);
    let (out, clean) = (dir.join("out"), dir.join("clean"));
    render(&a, &out, &["--frames", "0..3", "--quiet"]);
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let old_marker = marker(&out);
    let old_frame_2 = std::fs::read(out.join("frame_0002.png")).unwrap();
    render(&b, &out, &["--frames", "0..2", "--force", "--quiet"]);
    assert_ne!(marker(&out), old_marker, "the marker is rewritten");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read(out.join("frame_0002.png")).unwrap(),
        old_frame_2,
        "--force deletes nothing"
    );
    // Scene a's frame 2 is still there and decodes, but it is not b's: the marker
    // keeps it untrusted and --resume renders it again.
    assert_eq!(
        parsed(&out).untrusted.into_iter().collect::<Vec<_>>(),
        ["frame_0002.png"]
    );
    let summary = render(&b, &out, &["--frames", "0..3", "--resume"]);
    assert!(
        summary.contains("skipped 2 complete frame(s), re-rendered 1"),
        "{summary}"
    );
    assert!(parsed(&out).untrusted.is_empty(), "{}", marker(&out));
    render(&b, &clean, &["--frames", "0..3", "--quiet"]);
    assert_eq!(frames(&out), frames(&clean));
}

#[test]
fn resume_skips_verified_frames_and_rerenders_truncated_and_corrupt_ones() {
    let dir = temp("resume");
    let (a, _) = two_scenes(&dir);
    let (out, clean) = (dir.join("out"), dir.join("clean"));
    render(&a, &clean, &["--quiet"]);
    render(&a, &out, &["--frames", "0..5", "--quiet"]);
    // Frame 2 cut to half its bytes, frame 3 with one byte flipped in its pixel data,
    // frame 5 missing.
    let f2 = out.join("frame_0002.png");
    let bytes = std::fs::read(&f2).unwrap();
    std::fs::write(&f2, &bytes[..bytes.len() / 2]).unwrap();
    let f3 = out.join("frame_0003.png");
    let mut bytes = std::fs::read(&f3).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&f3, &bytes).unwrap();
    let mtime = |k: u32| {
        std::fs::metadata(out.join(format!("frame_{k:04}.png")))
            .unwrap()
            .modified()
            .unwrap()
    };
    let kept: Vec<_> = [0, 1, 4].iter().map(|&k| mtime(k)).collect();
    std::thread::sleep(Duration::from_millis(20));
    let summary = render(&a, &out, &["--resume"]);
    assert!(
        summary.contains("rendered 3 frame(s) 2..4, 5..6"),
        "{summary}"
    );
    assert!(
        summary.contains("resume: skipped 3 complete frame(s), re-rendered 2"),
        "{summary}"
    );
    let after: Vec<_> = [0, 1, 4].iter().map(|&k| mtime(k)).collect();
    assert_eq!(kept, after, "complete frames are not rewritten");
    assert_eq!(
        frames(&out),
        frames(&clean),
        "the final set equals a clean run"
    );
    // A frame of another size (the config edited by hand, marker kept) is redone too.
    let small = common::SMALL.replace("width = 64", "width = 32");
    let a2 = write_config(&dir, "a2.toml", &small);
    let mut m = marker(&out);
    let hash = |config: &Path| {
        let d = dir.join(format!(
            "probe-{}",
            config.file_name().unwrap().to_string_lossy()
        ));
        render(config, &d, &["--frames", "0", "--quiet"]);
        marker(&d)
    };
    m = m.replace(&marker(&clean), &hash(&a2));
    std::fs::write(out.join(".snowfall-scene"), m).unwrap();
    let summary = render(&a2, &out, &["--frames", "0..2", "--resume"]);
    assert!(
        summary.contains("skipped 0 complete frame(s), re-rendered 2"),
        "{summary}"
    );
}

#[test]
fn stale_temporary_files_of_a_killed_run_are_removed_and_no_others() {
    let dir = temp("stale");
    let (a, _) = two_scenes(&dir);
    let out = dir.join("out");
    render(&a, &out, &["--frames", "0", "--quiet"]);
    for name in [
        ".frame_0003.png.partial",
        ".frame_0004_basic.png.partial",
        "..snowfall-scene.partial",
        ".notes.txt.partial",
        "frame.partial",
    ] {
        std::fs::write(out.join(name), b"half a frame").unwrap();
    }
    let summary = render(&a, &out, &["--frames", "1"]);
    assert!(
        summary.contains("removed 3 stale temporary file(s)"),
        "{summary}"
    );
    assert_eq!(
        common::files(&out),
        [
            ".notes.txt.partial",
            ".snowfall-scene",
            "frame.partial",
            "frame_0000.png",
            "frame_0001.png"
        ]
    );
}

/// Whether `path` decodes fully as a PNG of 64 x 48.
fn decodes(path: &Path) -> bool {
    match image::open(path) {
        Ok(img) => (img.width(), img.height()) == (64, 48),
        Err(_) => false,
    }
}

#[test]
fn a_killed_run_leaves_only_complete_frames_and_resume_finishes_it_byte_for_byte() {
    let dir = temp("kill");
    // Slow-ish frames: the geometry reference at 64 samples per pixel on one thread.
    let a = write_config(
        &dir,
        "slow.toml",
        &common::edit(
            common::SMALL,
            &[("render", "renderer = \"geometry\"\nspp = 64")],
        ),
    );
    let (out, clean) = (dir.join("out"), dir.join("clean"));
    let mut child = bin()
        .arg("render")
        .arg(&a)
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    // Names only while the child runs: a `.partial` may be renamed between
    // listing the folder and reading it.
    let first = loop {
        let present = common::files(&out)
            .iter()
            .filter(|n| n.starts_with("frame_") && n.ends_with(".png"))
            .count();
        if present > 0 {
            break present;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before it could be killed");
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no frame appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    let present = frames(&out);
    assert!(
        first >= 1 && present.len() < 6,
        "killed mid-run: {present:?}"
    );
    for (name, _) in &present {
        assert!(decodes(&out.join(name)), "{name} is not a complete frame");
    }
    let summary = render(&a, &out, &["--resume", "--threads", "2"]);
    assert!(
        summary.contains(&format!("skipped {} complete frame(s)", present.len())),
        "{summary}"
    );
    render(&a, &clean, &["--quiet", "--threads", "2"]);
    assert_eq!(
        frames(&out),
        frames(&clean),
        "the final set equals a clean run"
    );
    assert!(
        !common::files(&out).iter().any(|n| n.ends_with(".partial")),
        "{:?}",
        common::files(&out)
    );
}

#[test]
fn help_explains_resume_and_force() {
    let run = bin().args(["render", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&run.stdout);
    for flag in ["--resume", "--force", "truncated", "another scene"] {
        assert!(text.contains(flag), "help lacks {flag}:\n{text}");
    }
}
