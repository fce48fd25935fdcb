//! Issue 13, item 6: progress in a farm log. With stderr not a terminal (here a
//! pipe), `render` prints one line per frame as it is written, in order, then the
//! summary; `study` one line per point and `inspect` one per stage; `--quiet` keeps
//! only errors.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("snowfall-progress", name)
}

fn snowfall(args: &[&str]) -> Output {
    common::snowfall(args)
}

fn small(dir: &Path, output: &str) -> String {
    let path = dir.join("small.toml");
    std::fs::write(&path, common::edit(common::SMALL, &[("output", output)])).unwrap();
    path.to_str().unwrap().to_string()
}

/// Checks `line` is `frame N (I/T) S.SS s -> PATH` (or `..., complete, kept -> PATH`).
fn check_frame_line(line: &str, number: u32, i: usize, total: usize, path: &Path, kept: bool) {
    let head = format!("frame {number} ({i}/{total}) ");
    assert!(line.starts_with(&head), "{line:?} should start {head:?}");
    let tail = if kept {
        format!(" s, complete, kept -> {}", path.display())
    } else {
        format!(" s -> {}", path.display())
    };
    assert!(line.ends_with(&tail), "{line:?} should end {tail:?}");
    let secs = &line[head.len()..line.len() - tail.len()];
    assert!(
        secs.parse::<f64>().is_ok_and(|s| s >= 0.0),
        "{line:?}: {secs:?}"
    );
}

#[test]
fn a_farm_log_gets_one_line_per_frame_in_order_then_the_summary() {
    let dir = temp_dir("render");
    let c = small(&dir, "first_frame = 1001");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let run = snowfall(&[
        "render",
        &c,
        "--out",
        o,
        "--frames",
        "1001..1004",
        "--threads",
        "2",
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    for (i, line) in lines[..3].iter().enumerate() {
        let n = 1001 + i as u32;
        check_frame_line(
            line,
            n,
            i + 1,
            3,
            &out.join(format!("frame_{n}.png")),
            false,
        );
    }
    assert!(
        lines[3].starts_with("rendered 3 frame(s) 1001..1004 of 'small'"),
        "{err}"
    );
    assert!(
        !err.contains('\r') && !err.contains('\u{1b}'),
        "no bar drawn: {err:?}"
    );
    // --resume: the kept frames get their line too.
    let run = snowfall(&[
        "render",
        &c,
        "--out",
        o,
        "--frames",
        "1002..1005",
        "--resume",
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    let lines: Vec<&str> = err.lines().collect();
    check_frame_line(lines[0], 1002, 1, 3, &out.join("frame_1002.png"), true);
    check_frame_line(lines[1], 1003, 2, 3, &out.join("frame_1003.png"), true);
    check_frame_line(lines[2], 1004, 3, 3, &out.join("frame_1004.png"), false);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn quiet_keeps_only_errors_and_the_other_subcommands_log_too() {
    let dir = temp_dir("quiet");
    let c = small(&dir, "");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    for args in [
        vec!["render", c.as_str(), "--out", o, "--frames", "0", "--quiet"],
        vec!["export", c.as_str(), "--frame", "0", "--out", o, "--quiet"],
        vec!["inspect", c.as_str(), "--levels", "3..", "--quiet"],
    ] {
        let run = snowfall(&args);
        assert!(run.status.success(), "{args:?}");
        assert_eq!(String::from_utf8_lossy(&run.stderr), "", "{args:?}");
    }
    // An error still prints under --quiet.
    let run = snowfall(&[
        "render",
        c.as_str(),
        "--out",
        o,
        "--frames",
        "99",
        "--quiet",
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).starts_with("error: --frames"));
    // inspect logs its stages, study its points, one line each as they finish.
    let run = snowfall(&["inspect", c.as_str(), "--levels", "3.."]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.lines().count() >= 1 && err.lines().all(|l| l.starts_with("inspect: ")),
        "{err}"
    );
    // export logs its three stages in order, then its summary.
    let xout = dir.join("export-out");
    let run = snowfall(&[
        "export",
        c.as_str(),
        "--frame",
        "0",
        "--out",
        xout.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert!(lines.len() >= 4, "{err}");
    assert!(lines[0].starts_with("export: frame 0: "), "{err}");
    assert!(lines[1].starts_with("export: meshes: "), "{err}");
    assert!(
        lines[2].starts_with("export: wrote 3 file(s) into "),
        "{err}"
    );
    assert!(lines[3].starts_with("exported frame 0 "), "{err}");
    std::fs::write(dir.join("scene.toml"), common::TINY_STUDY_SCENE).unwrap();
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "[study]\nname = \"t\"\nscene = \"scene.toml\"\nframes = \"0\"\nrepeats = 1\n[reference]\nspp = 4\n[sweep]\nmethod = [\"isotropic\", \"basic\"]\n",
    )
    .unwrap();
    let sout = dir.join("study-out");
    let run = snowfall(&[
        "study",
        study.to_str().unwrap(),
        "--out",
        sout.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let points: Vec<&str> = err.lines().filter(|l| l.starts_with("point ")).collect();
    assert_eq!(points.len(), 2, "{err}");
    assert!(
        points[0].contains("(1/2)") && points[1].contains("(2/2)"),
        "{err}"
    );
    assert!(
        err.lines().any(|l| l.starts_with("reference (4 spp) ")),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
