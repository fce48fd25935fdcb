//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::Path;

use snowfall::config::{self, SceneDesc};

/// A small, fast scene: 64 x 48 pixels, a few hundred flakes, some near the camera.
pub const SMALL: &str = r#"
[scene]
name = "small"
seed = 11
[output]
width = 64
height = 48
frames = 6
fps = 12
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 12
near = 0.05
far = 2.0
[snow]
density = 3000
prototypes = 3
size_mm = [3.0, 6.0]
[texture]
resolution = 32
# The defaults these tests were written against (before the defaults study chose
# improved, lod_bias -1, gamma 0.3): kept, so that each test measures what it did.
method = "isotropic"
lod_bias = 0
[shading]
gamma = 2.0
"#;

/// A tiny scene for sweeps: 40 x 24 pixels, 4 frames, 40 flakes and one flake in
/// front of the camera (`snowfall study` and `snowfall select` tests).
pub const TINY_STUDY_SCENE: &str = r#"
[output]
width = 40
height = 24
frames = 4
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 12
near = 0.05
far = 1.5
[snow]
count = 40
prototypes = 2
[texture]
resolution = 16
method = "isotropic"
lod_bias = 0
[shading]
gamma = 2.0
[[object]]
position = [0.0, 0.0, 0.12]
velocity = [0.0, 0.0, 1.5]
rotation_deg = [80, 0, 0]
"#;

/// Parses `text` as a config, panicking with the error (tests only).
pub fn scene(text: &str) -> SceneDesc {
    config::parse(text, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// `SMALL` with keys set or replaced per section, e.g.
/// `small_with(&[("shading", "gamma = 0.0")])` (several keys: separate lines).
pub fn small_with(edits: &[(&str, &str)]) -> SceneDesc {
    scene(&edit(SMALL, edits))
}

/// `base` with keys set or replaced per section.
pub fn edit(base: &str, edits: &[(&str, &str)]) -> String {
    let key_of = |line: &str| line.split('=').next().unwrap_or("").trim().to_string();
    let mut text = String::new();
    let mut pending: Vec<(&str, &str)> = edits.to_vec();
    let mut section = String::new();
    for line in base.lines() {
        if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = s.to_string();
            text.push_str(line);
            text.push('\n');
            pending.retain(|(s, extra)| {
                if *s == section {
                    text.push_str(extra);
                    text.push('\n');
                    false
                } else {
                    true
                }
            });
            continue;
        }
        let replaced = edits
            .iter()
            .any(|(s, extra)| *s == section && extra.lines().any(|l| key_of(l) == key_of(line)));
        if !replaced || !line.contains('=') {
            text.push_str(line);
            text.push('\n');
        }
    }
    for (s, extra) in pending {
        text.push_str(&format!("[{s}]\n{extra}\n"));
    }
    text
}

/// A fresh, empty temporary folder for one test (`prefix-<pid>-name`).
pub fn temp_dir(prefix: &str, name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Mean red-green balance `(R - G) / (R + G)` of the pixels brighter than the sky by
/// more than 0.01 in the top and bottom halves of `film` (`sky`: the same view without
/// the object, or `None` for a black sky), and their summed excess.
pub fn red_green_balance(
    film: &snowfall::film::Film,
    sky: Option<&snowfall::film::Film>,
) -> (f32, f32, glam::Vec3) {
    let (mut top, mut bottom, mut sum) = ((0.0, 0.0), (0.0, 0.0), glam::Vec3::ZERO);
    for (i, p) in film.pixels.iter().enumerate() {
        let s = sky.map_or(glam::Vec3::ZERO, |s| s.pixels[i]);
        let e = (*p - s).max(glam::Vec3::ZERO);
        if e.max_element() < 0.01 {
            continue;
        }
        sum += e;
        let b = (e.x - e.y) / (e.x + e.y);
        let half = if i / (film.width as usize) < film.height as usize / 2 {
            &mut top
        } else {
            &mut bottom
        };
        half.0 += b;
        half.1 += 1.0;
    }
    (top.0 / top.1, bottom.0 / bottom.1, sum)
}

/// Every file name in `dir`, sorted (hidden ones included; none if it is missing).
pub fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// Runs the `snowfall` binary with `args`.
pub fn snowfall(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .args(args)
        .output()
        .unwrap()
}

/// A CSV file's header and rows (no field of the study's CSVs holds a comma).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let csv = std::fs::read_to_string(path).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// The index of column `name` in a CSV `header`.
pub fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}
