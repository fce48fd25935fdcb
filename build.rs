//! Sets `SNOWFALL_VERSION` for `snowfall --version`: the package version, and the git
//! commit when the program is built from a checkout (`0.1.0 (commit 0d9a64c1b2e3)`).
//! Outside a checkout, or without git, it is the package version alone.

use std::path::PathBuf;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?;
    let text = text.trim();
    (!text.is_empty()).then(|| text.to_string())
}

fn main() {
    let version = env!("CARGO_PKG_VERSION");
    let commit = git(&["rev-parse", "--short=12", "HEAD"]);
    // Build again when HEAD moves: the HEAD file, the branch it names and the packed
    // refs, those of them that exist (cargo reruns a script on every build while a
    // path it watches is missing). In a linked worktree HEAD is in its own git dir
    // and the branches and packed refs in the common one, so both are watched.
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        let dir = PathBuf::from(dir);
        let common = git(&["rev-parse", "--git-common-dir"]).map_or(dir.clone(), PathBuf::from);
        let mut watched = vec![
            dir.join("HEAD"),
            dir.join("packed-refs"),
            common.join("packed-refs"),
        ];
        if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"]) {
            watched.push(dir.join(&head));
            watched.push(common.join(&head));
        }
        for path in watched.iter().filter(|p| p.is_file()) {
            println!("cargo:rerun-if-changed={}", path.display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
    let full = match commit {
        Some(c) => format!("{version} (commit {c})"),
        None => version.to_string(),
    };
    println!("cargo:rustc-env=SNOWFALL_VERSION={full}");
}
