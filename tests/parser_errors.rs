//! Issue 16, class 4: an error of the argument parser is one line that names the
//! flag and what is allowed, with a did-you-mean for a mistyped flag or command;
//! `--help` and `--version` print as usual.

mod common;
mod hostile;

use hostile::{bin, refused, setup};

#[test]
fn negative_and_bad_numbers_name_the_flag_and_the_range() {
    let cwd = setup("parser", "numbers");
    for (args, flag, allowed) in [
        (
            vec!["render", "scene.toml", "--threads", "-1"],
            "--threads",
            "1 to 256",
        ),
        (
            vec!["render", "scene.toml", "--threads", "x"],
            "--threads",
            "1 to 256",
        ),
        (
            vec!["render", "scene.toml", "--threads", "0"],
            "--threads",
            "1 to 256",
        ),
        (
            vec!["render", "scene.toml", "--frames", "-1..3"],
            "--frames",
            "allowed",
        ),
        (
            vec!["render", "scene.toml", "--spp", "-1"],
            "--spp",
            "1 to 4096",
        ),
        (
            vec!["render", "scene.toml", "--memory-budget", "-5"],
            "--memory-budget",
            "1 to 1048576",
        ),
        (
            vec!["render", "scene.toml", "--lease", "-3"],
            "--lease",
            "1 to 86400",
        ),
        (
            vec!["render", "scene.toml", "--shard", "-1/2"],
            "--shard",
            "allowed",
        ),
        (
            vec!["render", "scene.toml", "--order", "-x"],
            "--order",
            "allowed",
        ),
        (
            vec!["inspect", "scene.toml", "--levels", "-2"],
            "--levels",
            "allowed",
        ),
        (
            vec!["inspect", "scene.toml", "--orientations", "-4"],
            "--orientations",
            "allowed",
        ),
        (
            vec!["inspect", "scene.toml", "--memory-budget", "-1"],
            "--memory-budget",
            "allowed",
        ),
        (
            vec!["export", "scene.toml", "--frame", "-1", "--out", "e"],
            "--frame",
            "allowed",
        ),
        (
            vec!["study", "study.toml", "--threads", "-2"],
            "--threads",
            "1 to 256",
        ),
        (
            vec!["select", "select.toml", "--threads", "-2"],
            "--threads",
            "1 to 256",
        ),
        (
            vec!["study", "study.toml", "--lease", "-1", "--claim"],
            "--lease",
            "allowed",
        ),
        (
            vec!["preview", ".", "--every", "-1"],
            "--every",
            "1 to 100000",
        ),
        (
            vec!["preview", ".", "--width", "-5"],
            "--width",
            "16 to 4096",
        ),
    ] {
        let e = refused(&cwd, &args, 2, &[flag, allowed]);
        assert!(!e.contains("use '--"), "no misleading tip: {e}");
    }
}

#[test]
fn unknown_flags_and_commands_suggest_the_nearest() {
    let cwd = setup("parser", "unknown");
    for (args, parts) in [
        (
            vec!["render", "scene.toml", "--thraeds", "3"],
            vec![
                "--thraeds",
                "unknown flag",
                "did you mean '--threads'",
                "snowfall render --help",
            ],
        ),
        (
            vec!["render", "scene.toml", "--resum"],
            vec!["did you mean '--resume'"],
        ),
        (
            vec!["study", "study.toml", "--fresch"],
            vec!["did you mean '--fresh'"],
        ),
        (
            vec!["inspect", "scene.toml", "--orientation", "4"],
            vec!["did you mean '--orientations'"],
        ),
        (
            vec![
                "export",
                "scene.toml",
                "--frame",
                "0",
                "--out",
                "e",
                "--fromat",
                "ply",
            ],
            vec!["did you mean '--format'"],
        ),
        (vec!["status", ".", "--jsn"], vec!["did you mean '--json'"]),
        (
            vec!["render", "scene.toml", "--zzzzzz"],
            vec!["--zzzzzz", "unknown flag", "--help"],
        ),
        (
            vec!["render", "scene.toml", "extra"],
            vec!["'extra'", "unexpected argument"],
        ),
        (
            vec!["rendr", "scene.toml"],
            vec!["'rendr' is not a command", "did you mean 'render'"],
        ),
        (
            vec!["zzzz"],
            vec!["'zzzz' is not a command", "snowfall --help"],
        ),
        (vec!["render"], vec!["missing", "CONFIG"]),
        (
            vec!["render", "scene.toml", "--out"],
            vec!["--out", "needs a value"],
        ),
        (vec!["render", "scene.toml", "--quiet=yes"], vec!["--quiet"]),
    ] {
        refused(&cwd, &args, 2, &parts);
    }
    // A huge unknown flag is echoed cut.
    let huge = format!("--{}", "x".repeat(100_000));
    let e = refused(
        &cwd,
        &["render", "scene.toml", &huge],
        2,
        &["unknown flag", "..."],
    );
    assert!(e.len() < 400, "{} bytes", e.len());
}

#[test]
fn help_and_version_print_as_usual() {
    for args in [
        vec!["--help"],
        vec!["render", "--help"],
        vec!["study", "--help"],
        vec!["status", "--help"],
        vec!["help", "render"],
    ] {
        let o = bin().args(&args).output().unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{args:?}");
        assert!(out.contains("Usage:"), "{args:?}: {out}");
        assert!(out.lines().count() > 5, "{args:?}: {out}");
    }
    let o = bin().arg("--version").output().unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("snowfall "));
    // No command at all: the help, as before (clap's usage, exit 2).
    let o = bin().output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
}
