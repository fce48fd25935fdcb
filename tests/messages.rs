//! Issue 16, class 5: messages that say what is true (a frame beyond the shot is not
//! "empty", a small size is not "0.0 GiB", a FIFO is not "no such file", a folder
//! is not "missing"), an OBJ with a byte-order mark is read, a folder squatting on a
//! frame's temporary name blames no frame, and an echo is cut to about 80
//! characters.

mod common;
mod hostile;

use hostile::{ok, refused, setup};

#[test]
fn frames_beyond_the_shot_say_so_and_an_empty_range_says_empty() {
    let cwd = setup("messages", "frames");
    for (list, what) in [
        ("4294967295", "goes beyond the shot"),
        ("4294967294..4294967295", "goes beyond the shot"),
        ("6", "goes beyond the shot"),
        ("10..", "goes beyond the shot"),
        ("0..4294967295", "goes beyond the shot"),
        ("3..3", "an empty range"),
        ("4..2", "an empty range"),
        ("x", "is not a frame or a range"),
        ("1,,2", "has an empty item"),
    ] {
        let e = refused(
            &cwd,
            &["render", "scene.toml", "--frames", list],
            2,
            &["--frames", what],
        );
        assert!(!e.contains("is empty") || what.contains("empty"), "{e}");
    }
    for frame in ["4294967295", "6", "99999999999"] {
        let e = refused(
            &cwd,
            &["export", "scene.toml", "--frame", frame, "--out", "e"],
            2,
            &["--frame"],
        );
        assert!(!e.contains("is empty"), "{e}");
    }
}

#[test]
fn a_small_memory_budget_is_reported_in_mib_not_as_zero_gib() {
    let cwd = setup("messages", "budget");
    let e = refused(
        &cwd,
        &["render", "scene.toml", "--memory-budget", "1"],
        2,
        &["texture.resolution", "MiB", "1 MiB"],
    );
    assert!(!e.contains("0.0 GiB"), "{e}");
    let e = refused(
        &cwd,
        &["inspect", "scene.toml", "--memory-budget", "1"],
        2,
        &["MiB"],
    );
    assert!(!e.contains("0.0 GiB"), "{e}");
}

#[test]
fn an_object_path_says_what_it_is() {
    let cwd = setup("messages", "objects");
    assert!(std::process::Command::new("mkfifo")
        .arg(cwd.join("fifo.obj"))
        .status()
        .unwrap()
        .success());
    std::os::unix::fs::symlink("/dev/zero", cwd.join("zero.obj")).unwrap();
    std::os::unix::fs::symlink("fifo.obj", cwd.join("to-fifo.obj")).unwrap();
    std::fs::create_dir_all(cwd.join("dir.obj")).unwrap();
    std::os::unix::fs::symlink("gone.obj", cwd.join("dangling.obj")).unwrap();
    for (path, what) in [
        ("fifo.obj", "not a regular file"),
        ("zero.obj", "not a regular file"),
        ("to-fifo.obj", "not a regular file"),
        ("dir.obj", "is a folder"),
        ("dangling.obj", "symbolic link to nothing"),
        ("loop1", "symbolic link loop"),
        ("nowhere.obj", "no such file"),
    ] {
        let text = format!(
            "{}\n[[object]]\nshape = \"obj\"\npath = \"{path}\"\n",
            common::SMALL
        );
        std::fs::write(cwd.join("o.toml"), text).unwrap();
        let e = refused(
            &cwd,
            &["render", "o.toml", "--out", "x"],
            2,
            &["object[0].path", what],
        );
        if what != "no such file" {
            assert!(!e.contains("no such file"), "{e}");
        }
    }
    // The study's scene path, likewise.
    std::fs::create_dir_all(cwd.join("scenes")).unwrap();
    for (scene, what) in [
        ("scenes", "is a folder"),
        ("fifo.obj", "not a regular file"),
        ("missing.toml", "no such file"),
    ] {
        let text = hostile::STUDY.replace("scene.toml", scene);
        std::fs::write(cwd.join("s.toml"), text).unwrap();
        refused(
            &cwd,
            &["study", "s.toml", "--out", "x"],
            2,
            &["study.scene", what],
        );
    }
}

#[test]
fn an_obj_with_a_byte_order_mark_renders_like_one_without() {
    let cwd = setup("messages", "bom");
    let mesh = "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n";
    std::fs::write(cwd.join("plain.obj"), mesh).unwrap();
    std::fs::write(cwd.join("bom.obj"), format!("\u{feff}{mesh}")).unwrap();
    for name in ["plain", "bom"] {
        let text = format!(
            "{}\n[[object]]\nshape = \"obj\"\npath = \"{name}.obj\"\nposition = [0.0, 0.0, 0.3]\nsize_mm = 20\n",
            common::SMALL
        );
        std::fs::write(cwd.join(format!("{name}.toml")), text).unwrap();
        ok(
            &cwd,
            &[
                "render",
                &format!("{name}.toml"),
                "--frames",
                "0",
                "--out",
                name,
                "--quiet",
            ],
        );
    }
    assert_eq!(
        std::fs::read(cwd.join("plain/frame_0000.png")).unwrap(),
        std::fs::read(cwd.join("bom/frame_0000.png")).unwrap()
    );
    // A scene file with a byte-order mark is read too.
    std::fs::write(
        cwd.join("bom-scene.toml"),
        format!("\u{feff}{}", common::SMALL),
    )
    .unwrap();
    ok(
        &cwd,
        &[
            "render",
            "bom-scene.toml",
            "--frames",
            "0",
            "--out",
            "bs",
            "--quiet",
        ],
    );
}

#[test]
fn a_folder_on_a_frames_temporary_name_is_passed_over() {
    let cwd = setup("messages", "temp");
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default();
    if host.is_empty()
        || !host
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || ".-_".contains(c))
    {
        eprintln!("skipped: a host name this test cannot predict");
        return;
    }
    std::fs::create_dir_all(cwd.join("out")).unwrap();
    // `exec` keeps the shell's process id: the names the binary will try first.
    let script = |count: usize| {
        format!(
            "for n in $(seq 0 {}); do mkdir -p \"out/.frame_0000.png~{host}~$$~$n.partial\"; done; exec \"$0\" render scene.toml --frames 0 --out out --quiet",
            count - 1
        )
    };
    let bash = |script: &str| {
        std::process::Command::new("bash")
            .env_remove("RUST_BACKTRACE")
            .current_dir(&cwd)
            .args(["-c", script, env!("CARGO_BIN_EXE_snowfall")])
            .output()
            .unwrap()
    };
    let o = bash(&script(8));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(cwd.join("out/frame_0000.png").is_file());
    // Every name taken: the error names the temporary file, not the frame.
    std::fs::remove_dir_all(cwd.join("out")).unwrap();
    std::fs::create_dir_all(cwd.join("out")).unwrap();
    let o = bash(&script(200));
    let e = hostile::check_refusal(&o, 1, &["temporary file", ".partial"], "squatted");
    assert!(!e.starts_with("error: out/frame_0000.png:"), "{e}");
}

#[test]
fn study_suggestions_list_each_key_once_and_long_echoes_are_cut() {
    let cwd = setup("messages", "echo");
    let text = hostile::STUDY.replace("[study]\n", "[study]\nzzzzzzzzzzzzzzzz = 1\n");
    std::fs::write(cwd.join("s.toml"), text).unwrap();
    let e = refused(&cwd, &["study", "s.toml"], 2, &["valid keys"]);
    assert_eq!(e.matches("`scene`").count(), 1, "{e}");
    // A 1 MB unknown key, a 1 MB bad value, a 1 MB bad --set: short lines.
    let key = "k".repeat(1 << 20);
    let cases = [
        common::SMALL.replace("[output]", &format!("[output]\n{key} = 1")),
        common::SMALL.replace("seed = 11", &format!("seed = \"{key}\"")),
        common::SMALL.replace("method = \"isotropic\"", &format!("method = \"{key}\"")),
        format!(
            "{}\n[[object]]\nshape = \"obj\"\npath = \"{key}\"\n",
            common::SMALL
        ),
    ];
    for text in cases {
        std::fs::write(cwd.join("big.toml"), text).unwrap();
        let e = refused(&cwd, &["render", "big.toml"], 2, &["big.toml", "..."]);
        assert!(e.len() < 600, "{} bytes: {}", e.len(), &e[..300]);
    }
    let set = format!("texture.method={}", "k".repeat(100_000));
    let e = refused(
        &cwd,
        &["render", "scene.toml", "--set", &set],
        2,
        &["--set", "..."],
    );
    assert!(e.len() < 600, "{} bytes", e.len());
    let set = format!("{}=1", "k".repeat(100_000));
    let e = refused(&cwd, &["render", "scene.toml", "--set", &set], 2, &["..."]);
    assert!(e.len() < 600, "{} bytes", e.len());
}
