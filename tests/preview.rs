//! Issue 13, item 5: `snowfall preview DIR` writes an animated GIF of the shot at its
//! fps and a contact sheet of every Nth frame, from PNG and EXR frames; with
//! `[output] preview = true`, `render` writes both once the shot is complete.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use image::AnimationDecoder;

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("snowfall-preview", name)
}

fn snowfall(args: &[&str]) -> Output {
    common::snowfall(args)
}

fn ok(run: Output) -> String {
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{err}");
    err
}

/// Renders `SMALL` (6 frames at 12 fps) with `output` keys into `dir/out`.
fn render(dir: &Path, output: &str, flags: &[&str]) -> PathBuf {
    let config = dir.join("small.toml");
    std::fs::write(&config, common::edit(common::SMALL, &[("output", output)])).unwrap();
    let out = dir.join("out");
    let mut args = vec![
        "render",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(flags);
    ok(snowfall(&args));
    out
}

/// The GIF's frame count and each frame's delay in ms.
fn gif_frames(path: &Path) -> (usize, Vec<u32>, (u32, u32)) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(file)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    let delays = frames
        .iter()
        .map(|f| {
            let (n, d) = f.delay().numer_denom_ms();
            n / d
        })
        .collect();
    let size = frames[0].buffer().dimensions();
    (frames.len(), delays, size)
}

#[test]
fn the_gif_has_the_shots_frames_and_delay_and_the_sheet_its_tiles() {
    let dir = temp_dir("png");
    let out = render(&dir, "first_frame = 1001", &[]);
    let gif = dir.join("p/shot.gif");
    let sheet = dir.join("p/sheet.png");
    let err = ok(snowfall(&[
        "preview",
        out.to_str().unwrap(),
        "--gif",
        gif.to_str().unwrap(),
        "--sheet",
        sheet.to_str().unwrap(),
        "--every",
        "2",
        "--width",
        "32",
    ]));
    assert!(
        err.contains("6 frame(s)") && err.contains("3 tile(s)"),
        "{err}"
    );
    // 12 fps: 8 hundredths of a second a frame (GIF's unit), 32 px wide.
    let (n, delays, size) = gif_frames(&gif);
    assert_eq!(n, 6);
    assert!(delays.iter().all(|&d| d == 80), "{delays:?}");
    assert_eq!(size, (32, 24));
    // Three tiles (frames 1001, 1003, 1005) in a row, each under its label band.
    let img = image::open(&sheet).unwrap().to_rgb8();
    assert_eq!(img.width(), 3 * 32);
    assert!(
        img.height() > 24 && img.height() < 2 * 24,
        "{}",
        img.height()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn exr_frames_in_a_subfolder_preview_and_render_writes_previews_when_complete() {
    let dir = temp_dir("exr");
    let output = "format = \"exr\"\nbackground = \"transparent\"\npattern = \"f/snow.####.exr\"\npreview = true";
    // Part of the shot: no preview yet.
    let out = render(&dir, output, &["--frames", "0..3"]);
    assert!(!out.join("preview.gif").exists());
    // The whole shot: both written, from the EXR frames.
    let out = render(&dir, output, &["--resume"]);
    let (n, _, size) = gif_frames(&out.join("preview.gif"));
    assert_eq!((n, size), (6, (320, 240)));
    assert!(image::open(out.join("sheet.png")).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_preview_input_is_one_line_and_exit_2() {
    let dir = temp_dir("bad");
    let d = dir.to_str().unwrap();
    for (args, says) in [
        (vec!["preview", d], ".snowfall-scene"),
        (vec!["preview", d, "--width", "5"], "--width"),
        (vec!["preview", d, "--every", "0"], "--every"),
    ] {
        let run = snowfall(&args);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
