//! Helpers of the hostile-input tests (issue 16: tests/bad_paths.rs,
//! tests/parser_errors.rs, tests/messages.rs, tests/bounded.rs,
//! tests/marker_integrity.rs): run the binary in a folder of its own and check that
//! a refusal is one line with the right exit code, names what it must, does not
//! panic and writes nothing.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The binary, with no backtrace asked for and no thread count from outside.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snowfall"));
    c.env_remove("RUST_BACKTRACE")
        .env_remove("RAYON_NUM_THREADS");
    c
}

/// A fresh, empty folder for one case.
pub fn temp(prefix: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("snowfall-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every path under `dir` (relative, sorted; symbolic links listed, not followed),
/// with each file's size: what "nothing written" compares.
pub fn tree(dir: &Path) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            let size = if meta.is_file() { meta.len() } else { 0 };
            out.push((rel, size));
            if meta.is_dir() {
                stack.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Runs `cmd` and waits at most `limit`; a run that takes longer is killed and the
/// test fails (a FIFO or a device read must not block).
pub fn output_within(cmd: &mut Command, limit: Duration) -> Output {
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "still running after {limit:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Checks a refusal: exit `code`, one line on stderr holding every one of `parts`
/// and no panic, no raw OS error.
pub fn check_refusal(o: &Output, code: i32, parts: &[&str], what: &str) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(code), "{what}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{what}: one line: {e}");
    assert!(!e.contains("panicked"), "{what}: {e}");
    assert!(!e.contains("os error"), "{what}: a raw OS error: {e}");
    for p in parts {
        assert!(e.contains(p), "{what}: the message lacks {p:?}: {e}");
    }
    e
}

/// Runs the binary with `args` in `cwd` and checks the refusal ([`check_refusal`]),
/// and that nothing under `cwd` changed. Returns stderr.
pub fn refused(cwd: &Path, args: &[&str], code: i32, parts: &[&str]) -> String {
    let before = tree(cwd);
    let o = output_within(bin().current_dir(cwd).args(args), Duration::from_secs(60));
    let e = check_refusal(&o, code, parts, &format!("{args:?}"));
    assert_eq!(tree(cwd), before, "{args:?}: nothing written: {e}");
    e
}

/// Runs the binary with `args` in `cwd`; panics unless it exits 0.
pub fn ok(cwd: &Path, args: &[&str]) -> String {
    let o = output_within(bin().current_dir(cwd).args(args), Duration::from_secs(120));
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {e}");
    assert!(!e.contains("panicked"), "{args:?}: {e}");
    e
}

/// A study of `scene.toml` in one line per key (the smallest sweep).
pub const STUDY: &str = "[study]\nscene = \"scene.toml\"\nframes = \"0..1\"\nrepeats = 1\n[reference]\nspp = 2\n[sweep]\nmethod = [\"isotropic\"]\n";

/// A selection of `scene.toml` (train and test on it).
pub const SELECT: &str = "[select]\nname = \"sel\"\n[reference]\nspp = 2\n[sweep]\nmethod = [\"isotropic\"]\n[[scene]]\nname = \"a\"\nscene = \"scene.toml\"\ntrain = \"0..1\"\ntest = \"1..2\"\n";

/// `cwd` with `scene.toml` (the small scene), `study.toml`, `select.toml`, a
/// regular file `reg`, a dangling link `dangling` and a link loop `loop1`/`loop2`.
pub fn setup(prefix: &str, name: &str) -> PathBuf {
    let cwd = temp(prefix, name);
    std::fs::write(cwd.join("scene.toml"), crate::common::SMALL).unwrap();
    std::fs::write(cwd.join("study.toml"), STUDY).unwrap();
    std::fs::write(cwd.join("select.toml"), SELECT).unwrap();
    std::fs::write(cwd.join("reg"), "a file").unwrap();
    std::os::unix::fs::symlink("nowhere", cwd.join("dangling")).unwrap();
    std::os::unix::fs::symlink("loop2", cwd.join("loop1")).unwrap();
    std::os::unix::fs::symlink("loop1", cwd.join("loop2")).unwrap();
    cwd
}
