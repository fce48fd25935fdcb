//! Golden images: the PNG bytes of a few small scenes, checked against checksums
//! recorded here, rendered by separate processes on 1, 2 and 8 threads (on any number
//! of cores) and for a frame alone or within a range.
//!
//! The checksums change only when the images do. After a deliberate change of the
//! images, run `SNOWFALL_GOLDEN_PRINT=1 cargo test --release --test golden -- --nocapture`,
//! look at the new images, and paste the printed table over `GOLDEN`, saying why in the
//! commit.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// One golden scene: its name, its edits of `common::SMALL` (section, keys), and the
/// FNV-1a 64 checksum of its frame_0003.png.
type Golden = (&'static str, &'static [(&'static str, &'static str)], u64);

const GOLDEN: &[Golden] = &[
    ("isotropic", &[], 0xff82bff18773193c),
    (
        "improved",
        &[("texture", "method = \"improved\"")],
        0x583511ca5aca7713,
    ),
    (
        "basic",
        &[("texture", "method = \"basic\"\norientations = 24")],
        0xdba37c15b8551afc,
    ),
    (
        "shadows",
        &[("light", "shadows = true"), ("shading", "gamma = 0.8")],
        0xd0803b7309486eed,
    ),
    (
        "geometry",
        &[("render", "renderer = \"geometry\"\nspp = 4")],
        0x2a854b4cb0bd4904,
    ),
    // The program's defaults, which `common::SMALL` pins to the earlier ones
    // (isotropic, lod_bias 0, gamma 2): improved, lod_bias -1, gamma 0.3.
    (
        "defaults",
        &[
            ("texture", "method = \"improved\"\nlod_bias = -1"),
            ("shading", "gamma = 0.3"),
        ],
        0x4dfed92d34230192,
    ),
    (
        "blend",
        &[("texture", "lod_blend = 1.0\nlod_bias = -1.0")],
        0x1334572f194dff57,
    ),
];

fn render(config: &Path, out: &Path, frames: &str, threads: &str) {
    let run = Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .arg("render")
        .arg(config)
        .args(["--out"])
        .arg(out)
        .args(["--frames", frames, "--threads", threads, "--quiet"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn golden_images_on_any_thread_count_and_frame_subset() {
    let dir = common::temp_dir("snowfall-golden", "all");
    let print = std::env::var_os("SNOWFALL_GOLDEN_PRINT").is_some();
    let mut table = String::new();
    let mut wrong = Vec::new();
    for (name, edits, golden) in GOLDEN {
        let config: PathBuf = dir.join(format!("{name}.toml"));
        std::fs::write(&config, common::edit(common::SMALL, edits)).unwrap();
        let mut sums = Vec::new();
        for (frames, threads) in [("3", "1"), ("2..5", "2"), ("3..4", "8")] {
            let out = dir.join(format!("{name}-{threads}"));
            render(&config, &out, frames, threads);
            let bytes = std::fs::read(out.join("frame_0003.png")).unwrap();
            sums.push(snowfall::output::fnv1a(&bytes));
        }
        assert!(
            sums.iter().all(|s| *s == sums[0]),
            "{name}: frame 3 differs between runs on 1, 2 and 8 threads: {sums:x?}"
        );
        table += &format!("{name}: 0x{:016x}\n", sums[0]);
        if sums[0] != *golden {
            wrong.push(format!(
                "{name}: 0x{:016x} (recorded 0x{golden:016x})",
                sums[0]
            ));
        }
    }
    if print {
        eprintln!("{table}");
        return;
    }
    assert!(
        wrong.is_empty(),
        "golden images changed (see the top of tests/golden.rs):\n{}",
        wrong.join("\n")
    );
}
