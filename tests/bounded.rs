//! Issue 16, class 6: bounded resources on any input. A 10 MB unknown value or key
//! is refused in little memory (run under `ulimit -v`), every file read as input
//! is capped and must be a regular file (a FIFO or `/dev/zero` is refused at once,
//! never read), and `RAYON_NUM_THREADS` cannot pass the 256-thread limit.

mod common;
mod hostile;

use std::time::Duration;

use hostile::{bin, check_refusal, ok, output_within, refused, setup, tree};

/// Address space the memory-bounded runs get, in KiB (`ulimit -v`).
const LIMIT_KIB: u64 = 600_000;

/// Runs the binary with `args` in `cwd` under `ulimit -v LIMIT_KIB`.
fn bounded(cwd: &std::path::Path, args: &[&str]) -> std::process::Output {
    let script = format!("ulimit -v {LIMIT_KIB} || exit 99; exec \"$0\" \"$@\"");
    let mut cmd = std::process::Command::new("bash");
    cmd.env_remove("RUST_BACKTRACE")
        .env_remove("RAYON_NUM_THREADS")
        .current_dir(cwd)
        .args(["-c", &script, env!("CARGO_BIN_EXE_snowfall")])
        .args(args);
    output_within(&mut cmd, Duration::from_secs(60))
}

#[test]
fn a_ten_megabyte_unknown_value_or_key_is_refused_under_a_memory_limit() {
    let cwd = setup("bounded", "memory");
    let huge = "k".repeat(10 << 20);
    let cases = [
        (
            common::SMALL.replace("method = \"isotropic\"", &format!("method = \"{huge}\"")),
            "texture.method",
        ),
        (
            common::SMALL.replace("[output]", &format!("[output]\nview = \"{huge}\"")),
            "output.view",
        ),
        (
            common::SMALL.replace("[output]", &format!("[output]\n{huge} = 1")),
            "output.",
        ),
        (
            common::SMALL.replace("[output]", &format!("[{huge}]\n[output]")),
            "unknown section",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(cwd.join("huge.toml"), text).unwrap();
        let before = tree(&cwd);
        let o = bounded(&cwd, &["render", "huge.toml", "--out", "x"]);
        let e = check_refusal(&o, 2, &["huge.toml", key, "..."], key);
        assert!(e.len() < 1000, "{} bytes", e.len());
        assert_eq!(tree(&cwd), before);
    }
    // In a study file too (its own keys and a sweep's values).
    let study = hostile::STUDY.replace(
        "method = [\"isotropic\"]",
        &format!("method = [\"{huge}\"]"),
    );
    std::fs::write(cwd.join("huge-study.toml"), study).unwrap();
    let o = bounded(&cwd, &["study", "huge-study.toml", "--out", "x"]);
    check_refusal(&o, 2, &["huge-study.toml", "..."], "study");
    // The limit leaves room for a real run: a small render works under it.
    let o = bounded(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "fine",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn input_files_that_are_not_regular_or_too_big_are_refused_without_reading() {
    let cwd = setup("bounded", "files");
    assert!(std::process::Command::new("mkfifo")
        .arg(cwd.join("fifo"))
        .status()
        .unwrap()
        .success());
    std::os::unix::fs::symlink("/dev/zero", cwd.join("zero")).unwrap();
    std::os::unix::fs::symlink("fifo", cwd.join("to-fifo")).unwrap();
    // 17 MiB of comment: past the 16 MiB cap of a config file.
    let mut big = common::SMALL.to_string();
    big.push_str(&format!("# {}\n", "x".repeat(17 << 20)));
    std::fs::write(cwd.join("big.toml"), big).unwrap();
    for (file, what) in [
        ("fifo", "not a regular file"),
        ("zero", "not a regular file"),
        ("to-fifo", "not a regular file"),
        ("big.toml", "larger than 16777216 bytes"),
        (".", "is a folder"),
    ] {
        for cmd in [
            vec!["render", file],
            vec!["inspect", file],
            vec!["export", file, "--frame", "0", "--out", "x"],
            vec!["study", file],
            vec!["select", file],
        ] {
            refused(&cwd, &cmd, 2, &[what]);
        }
    }
    // A mesh, a material library, and a study's scene that are devices or FIFOs.
    for path in ["zero", "fifo", "to-fifo"] {
        let text = format!(
            "{}\n[[object]]\nshape = \"obj\"\npath = \"{path}\"\n",
            common::SMALL
        );
        std::fs::write(cwd.join("o.toml"), text).unwrap();
        refused(
            &cwd,
            &["render", "o.toml"],
            2,
            &["object[0].path", "not a regular file"],
        );
        std::fs::write(
            cwd.join("s.toml"),
            hostile::STUDY.replace("scene.toml", path),
        )
        .unwrap();
        refused(
            &cwd,
            &["study", "s.toml"],
            2,
            &["study.scene", "not a regular file"],
        );
    }
    std::fs::write(
        cwd.join("m.obj"),
        "mtllib zero\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let text = format!(
        "{}\n[[object]]\nshape = \"obj\"\npath = \"m.obj\"\n",
        common::SMALL
    );
    std::fs::write(cwd.join("m.toml"), text).unwrap();
    refused(
        &cwd,
        &["render", "m.toml", "--out", "mx"],
        2,
        &["not a regular file"],
    );
}

#[test]
fn output_folder_files_that_are_devices_are_not_read() {
    let cwd = setup("bounded", "outputs");
    // A marker that is a link to /dev/zero: refused at once by render, status, preview.
    std::fs::create_dir_all(cwd.join("z")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", cwd.join("z/.snowfall-scene")).unwrap();
    refused(
        &cwd,
        &["render", "scene.toml", "--out", "z"],
        2,
        &["--out", "not a regular file"],
    );
    refused(&cwd, &["status", "z"], 2, &["not a regular file"]);
    refused(&cwd, &["preview", "z"], 2, &["not a regular file"]);
    // A frame that is a link to /dev/zero: --resume does not read it, but renders the
    // frame (the link is replaced, its target untouched).
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..2",
            "--out",
            "r",
            "--quiet",
        ],
    );
    std::fs::remove_file(cwd.join("r/frame_0001.png")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", cwd.join("r/frame_0001.png")).unwrap();
    let e = ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..2",
            "--out",
            "r",
            "--resume",
        ],
    );
    assert!(
        e.contains("skipped 1 complete frame(s), re-rendered 1"),
        "{e}"
    );
    assert!(cwd
        .join("r/frame_0001.png")
        .symlink_metadata()
        .unwrap()
        .is_file());
    std::fs::remove_file(cwd.join("r/frame_0001.png")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", cwd.join("r/frame_0001.png")).unwrap();
    let o = output_within(
        bin().current_dir(&cwd).args(["status", "r"]),
        Duration::from_secs(60),
    );
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn rayon_num_threads_cannot_pass_the_thread_limit() {
    let cwd = setup("bounded", "threads");
    for (value, args) in [
        (
            "3000",
            vec!["render", "scene.toml", "--frames", "0", "--out", "x"],
        ),
        (
            "257",
            vec!["render", "scene.toml", "--frames", "0", "--out", "x"],
        ),
        (
            "many",
            vec!["render", "scene.toml", "--frames", "0", "--out", "x"],
        ),
        (
            "-1",
            vec!["render", "scene.toml", "--frames", "0", "--out", "x"],
        ),
        ("3000", vec!["inspect", "scene.toml"]),
        (
            "3000",
            vec!["export", "scene.toml", "--frame", "0", "--out", "x"],
        ),
        ("3000", vec!["study", "study.toml", "--out", "x"]),
    ] {
        let before = tree(&cwd);
        let o = output_within(
            bin()
                .current_dir(&cwd)
                .env("RAYON_NUM_THREADS", value)
                .args(&args),
            Duration::from_secs(60),
        );
        check_refusal(&o, 2, &["RAYON_NUM_THREADS", "1 to 256"], value);
        assert_eq!(tree(&cwd), before);
    }
    // --threads decides when given; a valid variable, or 0 (one per core), is obeyed.
    for (value, extra) in [
        ("3000", vec!["--threads", "2"]),
        ("2", vec![]),
        ("0", vec![]),
    ] {
        let mut args = vec![
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "ok",
            "--quiet",
        ];
        args.extend(extra);
        let o = output_within(
            bin()
                .current_dir(&cwd)
                .env("RAYON_NUM_THREADS", value)
                .args(&args),
            Duration::from_secs(60),
        );
        assert!(
            o.status.success(),
            "{value}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
