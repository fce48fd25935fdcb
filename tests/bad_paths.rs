//! Issue 16, class 3: every bad path is exit 2, one line, naming the flag or key,
//! checked before anything is built or written; the same for every subcommand's
//! path flags (render, inspect, export, study, select, preview, status).

mod common;
mod hostile;

use hostile::{ok, refused, setup};

/// A name of `n` bytes.
fn long(n: usize) -> String {
    "a".repeat(n)
}

#[test]
fn out_under_a_file_a_dangling_link_or_a_loop_is_refused_by_every_subcommand() {
    let cwd = setup("paths", "kinds");
    let (n300, deep) = (long(300), format!("d/{}/x", long(300)));
    // (the path, what the message says)
    let bad: Vec<(&str, &str)> = vec![
        ("reg", "is not a folder"),
        ("reg/sub", "reg is not a folder"),
        ("reg/sub/deeper", "reg is not a folder"),
        ("dangling", "symbolic link to nothing"),
        ("dangling/sub", "symbolic link to nothing"),
        ("loop1", "symbolic link loop"),
        ("loop1/sub", "symbolic link loop"),
        (&n300, "has a name of 300 bytes"),
        (&deep, "has a name of 300 bytes"),
    ];
    for (path, what) in &bad {
        for args in [
            vec!["render", "scene.toml", "--frames", "0", "--out", path],
            vec!["export", "scene.toml", "--frame", "0", "--out", path],
            vec!["study", "study.toml", "--out", path],
            vec!["select", "select.toml", "--out", path],
        ] {
            refused(&cwd, &args, 2, &["--out", what]);
        }
        refused(
            &cwd,
            &["inspect", "scene.toml", "--write", path],
            2,
            &["--write", what],
        );
    }
    // A folder that takes no new file: /proc, and /sys where it is mounted read-only
    // (containers; as root a permission bit would not stop a write).
    for path in ["/proc/snowfall-out", "/proc/snowfall-out/sub"] {
        refused(
            &cwd,
            &["render", "scene.toml", "--frames", "0", "--out", path],
            2,
            &["--out", "cannot be written in"],
        );
    }
    // A path longer than any the system takes.
    let too_long = vec![long(200); 25].join("/");
    refused(
        &cwd,
        &["render", "scene.toml", "--out", &too_long],
        2,
        &["--out", "longer than the 4095"],
    );
}

#[test]
fn a_default_out_folder_that_cannot_be_made_names_the_name_key() {
    let cwd = setup("paths", "default");
    let name = long(300);
    let set = format!("scene.name={name}");
    refused(
        &cwd,
        &["render", "scene.toml", "--frames", "0", "--set", &set],
        2,
        &["scene.name", "out/NAME", "has a name of 300 bytes"],
    );
    // The same name in the file.
    let text = common::SMALL.replace("name = \"small\"", &format!("name = \"{name}\""));
    std::fs::write(cwd.join("long.toml"), text).unwrap();
    refused(
        &cwd,
        &["render", "long.toml", "--frames", "0"],
        2,
        &["scene.name"],
    );
    // `out` a file: the default out/NAME lies under it.
    std::fs::write(cwd.join("out"), "not a folder").unwrap();
    refused(
        &cwd,
        &["render", "scene.toml", "--frames", "0"],
        2,
        &["scene.name", "out is not a folder"],
    );
    let study = hostile::STUDY.replace("[study]\n", &format!("[study]\nname = \"{name}\"\n"));
    std::fs::write(cwd.join("long-study.toml"), study).unwrap();
    std::fs::remove_file(cwd.join("out")).unwrap();
    refused(&cwd, &["study", "long-study.toml"], 2, &["study.name"]);
    let select = hostile::SELECT.replace("name = \"sel\"", &format!("name = \"{name}\""));
    std::fs::write(cwd.join("long-select.toml"), select).unwrap();
    refused(&cwd, &["select", "long-select.toml"], 2, &["select.name"]);
}

#[test]
fn a_marker_or_frame_name_held_by_a_folder_or_a_fifo_is_refused_up_front() {
    let cwd = setup("paths", "squat");
    for (name, what) in [
        (".snowfall-scene", "is a folder"),
        ("frame_0000.png", "is a folder"),
    ] {
        let out = cwd.join(format!("out-{}", name.trim_start_matches('.')));
        std::fs::create_dir_all(out.join(name)).unwrap();
        let out = out.file_name().unwrap().to_str().unwrap().to_string();
        refused(
            &cwd,
            &["render", "scene.toml", "--frames", "0", "--out", &out],
            2,
            &["--out", name, what],
        );
        refused(
            &cwd,
            &[
                "render",
                "scene.toml",
                "--frames",
                "0",
                "--out",
                &out,
                "--force",
                "--resume",
            ],
            2,
            &["--out", name],
        );
    }
    // A FIFO where the marker belongs (a read would block).
    std::fs::create_dir_all(cwd.join("fifo-out")).unwrap();
    let fifo = cwd.join("fifo-out/.snowfall-scene");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    refused(
        &cwd,
        &["render", "scene.toml", "--frames", "0", "--out", "fifo-out"],
        2,
        &["--out", "not a regular file"],
    );
    refused(&cwd, &["status", "fifo-out"], 2, &["not a regular file"]);
    refused(&cwd, &["preview", "fifo-out"], 2, &["not a regular file"]);
    // The pattern's folder is a file.
    std::fs::create_dir_all(cwd.join("pat")).unwrap();
    std::fs::write(cwd.join("pat/frames"), "a file").unwrap();
    refused(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "pat",
            "--set",
            "output.pattern=frames/snow.####.png",
        ],
        2,
        &["--out", "pat/frames", "is not a folder"],
    );
}

#[test]
fn status_and_preview_paths_are_one_line_too() {
    let cwd = setup("paths", "status");
    for (dir, what) in [
        ("reg", "not a folder"),
        ("dangling", "not a folder"),
        ("loop1", "not a folder"),
        ("missing", "not a folder"),
        (".", "no .snowfall-scene marker"),
    ] {
        refused(&cwd, &["status", dir], 2, &[what]);
    }
    std::fs::create_dir_all(cwd.join("m/.snowfall-scene")).unwrap();
    refused(&cwd, &["status", "m"], 2, &["is a folder"]);
    refused(&cwd, &["preview", "m"], 2, &["is a folder"]);
    // preview's output files: a folder, under a file, a dangling link, a long name.
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0..2",
            "--out",
            "shot",
            "--quiet",
        ],
    );
    std::fs::create_dir_all(cwd.join("gifdir")).unwrap();
    let n300 = format!("{}.gif", long(300));
    for (flag, path, what) in [
        ("--gif", "gifdir", "is a folder"),
        ("--gif", "reg/x.gif", "is not a folder"),
        ("--sheet", "dangling", "symbolic link to nothing"),
        ("--sheet", "loop1/s.png", "symbolic link loop"),
        ("--gif", n300.as_str(), "longer than the 255"),
    ] {
        refused(&cwd, &["preview", "shot", flag, path], 2, &[flag, what]);
    }
}

#[test]
fn a_folder_to_make_is_fine_and_a_link_to_a_folder_is_followed() {
    let cwd = setup("paths", "fine");
    std::fs::create_dir_all(cwd.join("real")).unwrap();
    std::os::unix::fs::symlink("real", cwd.join("link")).unwrap();
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "link",
            "--quiet",
        ],
    );
    assert!(cwd.join("real/frame_0000.png").is_file());
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            "new/deeper",
            "--quiet",
        ],
    );
    assert!(cwd.join("new/deeper/frame_0000.png").is_file());
    // A name of exactly 255 bytes is allowed.
    let n255 = long(255);
    ok(
        &cwd,
        &[
            "render",
            "scene.toml",
            "--frames",
            "0",
            "--out",
            &n255,
            "--quiet",
        ],
    );
}
