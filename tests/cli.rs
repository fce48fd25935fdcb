//! The binary as a user runs it: frames on disk, determinism byte for byte, and bad
//! input that exits with code 2 and writes nothing.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
}

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-cli", name)
}

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn render(config: &Path, out: &Path, extra: &[&str]) -> Output {
    let out = bin()
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "render failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn renders_a_sequence_with_a_summary() {
    let dir = temp("sequence");
    let config = write_config(&dir, common::SMALL);
    let out = dir.join("frames");
    let run = bin()
        .arg("render")
        .arg(&config)
        .args(["--frames", "1..4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success());
    assert_eq!(
        common::files(&out),
        [
            ".snowfall-scene",
            "frame_0001.png",
            "frame_0002.png",
            "frame_0003.png"
        ]
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    for part in [
        "rendered 3 frame(s) 1..4",
        "in view per frame",
        "textures built",
        "fall paths",
        "BVH",
        "rendering",
        "writing",
        "per frame",
        "camera rays",
    ] {
        assert!(stderr.contains(part), "summary lacks '{part}':\n{stderr}");
    }
    let img = image::open(out.join("frame_0002.png")).unwrap();
    assert_eq!((img.width(), img.height()), (64, 48));
}

#[test]
fn same_bytes_whatever_the_thread_count_and_frame_subset() {
    let dir = temp("determinism");
    let config = write_config(&dir, common::SMALL);
    let (one, two, alone) = (dir.join("one"), dir.join("two"), dir.join("alone"));
    render(&config, &one, &["--frames", "0..4", "--threads", "1"]);
    render(&config, &two, &["--frames", "0..4", "--threads", "2"]);
    render(&config, &alone, &["--frames", "2..3", "--threads", "2"]);
    for k in 0..4 {
        let name = format!("frame_{k:04}.png");
        let a = std::fs::read(one.join(&name)).unwrap();
        let b = std::fs::read(two.join(&name)).unwrap();
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
    let a = std::fs::read(one.join("frame_0002.png")).unwrap();
    let c = std::fs::read(alone.join("frame_0002.png")).unwrap();
    assert!(
        a == c,
        "frame 2 rendered alone differs from frame 2 of 0..4"
    );
    assert_ne!(
        std::fs::read(one.join("frame_0001.png")).unwrap(),
        a,
        "frames differ over time"
    );
}

#[test]
fn several_methods_give_one_image_each_the_same_bytes_on_any_thread_count() {
    let dir = temp("methods");
    let text = common::edit(
        common::SMALL,
        &[
            ("light", "shadows = true"),
            (
                "texture",
                "method = [\"isotropic\", \"basic\", \"improved\"]\norientations = [24, 96]",
            ),
        ],
    );
    let config = write_config(&dir, &text);
    let (one, two) = (dir.join("one"), dir.join("two"));
    render(&config, &one, &["--frames", "1..3", "--threads", "1"]);
    render(&config, &two, &["--frames", "2..3", "--threads", "2"]);
    let mut expect = vec![".snowfall-scene".to_string()];
    for k in 1..3 {
        for m in ["basic", "improved", "isotropic"] {
            expect.push(format!("frame_{k:04}_{m}.png"));
        }
    }
    assert_eq!(common::files(&one), expect);
    for m in ["isotropic", "basic", "improved"] {
        let name = format!("frame_0002_{m}.png");
        let a = std::fs::read(one.join(&name)).unwrap();
        let b = std::fs::read(two.join(&name)).unwrap();
        assert!(
            a == b,
            "{name} differs between 1 thread with frames 1..3 and 2 threads alone"
        );
    }
    let a = std::fs::read(one.join("frame_0002_isotropic.png")).unwrap();
    let b = std::fs::read(one.join("frame_0002_improved.png")).unwrap();
    assert_ne!(a, b, "the methods draw differently");
}

#[test]
fn a_different_seed_changes_the_image() {
    let dir = temp("seed");
    let a = write_config(&dir, common::SMALL);
    let other = dir.join("other.toml");
    std::fs::write(&other, common::SMALL.replace("seed = 11", "seed = 12")).unwrap();
    render(&a, &dir.join("a"), &["--frames", "0..1"]);
    render(&other, &dir.join("b"), &["--frames", "0..1"]);
    assert_ne!(
        std::fs::read(dir.join("a/frame_0000.png")).unwrap(),
        std::fs::read(dir.join("b/frame_0000.png")).unwrap()
    );
}

/// Runs `render` on a broken input and checks the exit code, the one-line message and
/// that no output folder appeared.
fn assert_rejected(config_text: Option<&str>, extra: &[&str], expect: &[&str]) {
    let dir = temp(&format!(
        "bad-{:x}",
        fxhash(config_text.unwrap_or(""), extra)
    ));
    let config = match config_text {
        Some(t) => write_config(&dir, t),
        None => dir.join("missing.toml"),
    };
    assert_refused(&config, &dir.join("out"), extra, expect);
}

/// `render config --out out extra` exits with 2, prints one line holding every
/// `expect`, and writes nothing.
fn assert_refused(config: &Path, out: &Path, extra: &[&str], expect: &[&str]) {
    let run = bin()
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(
        run.status.code(),
        Some(2),
        "exit code for {expect:?}: {stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for e in expect {
        assert!(stderr.contains(e), "message lacks '{e}': {stderr}");
    }
    assert!(!out.exists(), "nothing written for {expect:?}");
}

fn fxhash(a: &str, b: &[&str]) -> u64 {
    let mut h: u64 = 1469598103934665603;
    for byte in a.bytes().chain(b.iter().flat_map(|s| s.bytes())) {
        h = (h ^ byte as u64).wrapping_mul(1099511628211);
    }
    h
}

#[test]
fn bad_input_exits_2_with_one_line_and_writes_nothing() {
    assert_rejected(None, &[], &["missing.toml"]);
    assert_rejected(Some("[output\nwidth = 3"), &[], &["scene.toml", "line 1"]);
    assert_rejected(
        Some("[camera]\nfovdeg = 30"),
        &[],
        &["camera.fovdeg", "fov_deg"],
    );
    assert_rejected(
        Some("[output]\nwidth = \"640\""),
        &[],
        &["output.width", "integer"],
    );
    assert_rejected(Some("[snow]\ndensity = -1"), &[], &["snow.density"]);
    assert_rejected(
        Some("[texture]\nresolution = 0"),
        &[],
        &["texture.resolution"],
    );
    assert_rejected(
        Some("[camera]\nposition = [0,0,0]\ntarget = [0,1,0]\nup = [0,1,0]"),
        &[],
        &["camera.up", "parallel"],
    );
    assert_rejected(
        Some(common::SMALL),
        &["--frames", "4..99"],
        &["--frames", "beyond"],
    );
    assert_rejected(Some(common::SMALL), &["--frames", "x"], &["--frames"]);
    assert_rejected(Some(common::SMALL), &["--threads", "0"], &["--threads"]);
    assert_rejected(
        Some(common::SMALL),
        &["--threads", "100000"],
        &["--threads", "1 to 256"],
    );
    assert_rejected(
        Some(common::SMALL),
        &["--renderer", "triangles"],
        &["--renderer", "\"geometry\""],
    );
    assert_rejected(
        Some(common::SMALL),
        &["--spp", "0"],
        &["--spp", "1 to 4096"],
    );
    assert_rejected(Some(common::SMALL), &["--spp", "4097"], &["--spp"]);
    assert_rejected(Some(common::SMALL), &["--spp", "many"], &["--spp"]);
    assert_rejected(
        Some("[render]\nrenderer = \"geom\""),
        &[],
        &["render.renderer", "geometry"],
    );
    assert_rejected(Some("[render]\nspp = 0"), &[], &["render.spp"]);
}

#[test]
fn help_explains_every_flag() {
    let run = bin().args(["render", "--help"]).output().unwrap();
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    for flag in [
        "--frames",
        "--out",
        "--threads",
        "--quiet",
        "--renderer",
        "--spp",
        "A..B",
    ] {
        assert!(text.contains(flag), "help lacks {flag}:\n{text}");
    }
    // The top-level help: one line per subcommand, and the exit codes.
    let run = bin().arg("--help").output().unwrap();
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    for command in ["render", "inspect", "export", "study"] {
        let lines = text
            .lines()
            .filter(|l| l.trim_start().starts_with(&format!("{command} ")))
            .count();
        assert_eq!(lines, 1, "{command} should have one line:\n{text}");
    }
    for code in [
        "Exit codes",
        "0  done",
        "1  a failure while running",
        "2  bad input",
    ] {
        assert!(text.contains(code), "help lacks {code:?}:\n{text}");
    }
}

#[test]
fn version_names_the_commit_when_built_from_a_checkout() {
    let run = bin().arg("--version").output().unwrap();
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(
        text.starts_with(&format!("snowfall {}", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    if let Some(head) = head.ok().filter(|h| h.status.success()) {
        let commit = String::from_utf8_lossy(&head.stdout).trim().to_string();
        assert!(
            text.contains(&format!("(commit {commit})")),
            "{text} lacks {commit}"
        );
    }
}

#[test]
fn too_many_flakes_is_refused_before_anything_is_written() {
    assert_rejected(
        Some("[snow]\ndensity = 1e6\n[camera]\nfar = 100"),
        &[],
        &["scene.toml", "snow.density", "at most 4000000"],
    );
}

#[test]
fn textures_too_large_for_memory_are_refused_before_anything_is_written() {
    assert_rejected(
        Some("[texture]\nmethod = \"isotropic\"\nresolution = 512\n[snow]\nprototypes = 8"),
        &[],
        &["scene.toml", "texture.resolution", "GiB"],
    );
    // The basic type's spheres: 8192 floats per occupied voxel of every level.
    assert_rejected(
        Some("[texture]\nmethod = \"basic\"\nresolution = 512\norientations = 8192\n[snow]\ncount = 10"),
        &[],
        &["scene.toml", "texture.orientations", "GiB"],
    );
    // A later method's refusal stops the run before the first method writes.
    assert_rejected(
        Some("[texture]\nmethod = [\"isotropic\", \"basic\"]\nresolution = 512\norientations = 8192\n[snow]\ncount = 10\nprototypes = 2"),
        &[],
        &["scene.toml", "texture.orientations", "GiB"],
    );
}

/// Broken meshes named by `[[object]] shape = "obj"`, through the binary: exit 2, one
/// line naming the mesh file and its line, and nothing written.
#[test]
fn broken_meshes_exit_2_name_the_line_and_write_nothing() {
    let cases: &[(&[u8], &[&str])] = &[
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", &["line 4"]),
        (b"v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", &["line 2"]),
        (b"v 0 0 0\nv 1 0 0\nv 0 NaN 0\nf 1 2 3\n", &["line 3"]),
        (b"v 0 0 0\nv 1 0 0\nf 1 2\n", &["line 3"]),
        (b"", &["mesh.obj"]),
        (
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl nowhere\nf 1 2 3\n",
            &["line 4"],
        ),
        (b"\xff\xfe\x00garbage\x01\x02\n", &["mesh.obj"]),
    ];
    for (i, (obj, expect)) in cases.iter().enumerate() {
        let dir = temp(&format!("mesh-{i}"));
        std::fs::write(dir.join("mesh.obj"), obj).unwrap();
        let config = write_config(
            &dir,
            &format!(
                "{}[[object]]\nshape = \"obj\"\npath = \"mesh.obj\"\n",
                common::SMALL
            ),
        );
        let mut expect = expect.to_vec();
        expect.push("mesh.obj");
        assert_refused(&config, &dir.join("out"), &[], &expect);
    }
}
