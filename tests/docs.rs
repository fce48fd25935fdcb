//! The documentation a user reads stays true to the code: `docs/config.md` is the
//! reference generated from the config schema (rewrite it with
//! `SNOWFALL_UPDATE_DOCS=1 cargo test --release --test docs`), every key has its text,
//! and nothing in the repository points at a file outside it.

use std::path::{Path, PathBuf};

use snowfall::config::reference::{markdown, schema, KEYS};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn config_reference_is_current() {
    let path = root().join("docs/config.md");
    let fresh = markdown();
    if std::env::var_os("SNOWFALL_UPDATE_DOCS").is_some() {
        std::fs::write(&path, &fresh).expect("write docs/config.md");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "docs/config.md is stale: the config schema changed. Rewrite it with \
         `SNOWFALL_UPDATE_DOCS=1 cargo test --release --test docs` and commit it"
    );
}

#[test]
fn every_key_has_its_text_and_every_text_a_key() {
    let keys = schema();
    assert!(
        keys.len() > 60,
        "the schema walk met only {} keys",
        keys.len()
    );
    for k in &keys {
        let text = KEYS.iter().find(|t| t.key == k.path);
        assert!(
            text.is_some_and(|t| !t.meaning.is_empty()),
            "config key {} has no text in src/config/reference.rs",
            k.path
        );
    }
    for t in KEYS {
        assert!(
            keys.iter().any(|k| k.path == t.key),
            "src/config/reference.rs describes {}, which the schema does not read",
            t.key
        );
    }
}

/// Every text file of the repository that a user or a contributor reads: sources,
/// tests, docs, configs, scripts.
fn tracked_text_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root().to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !matches!(
                    name.as_str(),
                    "target" | "out" | ".git" | "corpus" | "artifacts"
                ) {
                    stack.push(p);
                }
            } else if [".rs", ".md", ".toml", ".sh", ".py", ".yaml", ".yml", "run"]
                .iter()
                .any(|ext| name.ends_with(ext))
            {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn nothing_points_outside_the_repository() {
    // The names of files that live beside the repository, not in it.
    let outside = ["../shared", "spec/method.md", "DESIGN.md", "seed/000_"];
    let files = tracked_text_files();
    assert!(files.len() > 50, "found only {} files", files.len());
    let mut found = Vec::new();
    for f in &files {
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        if f.ends_with("tests/docs.rs") {
            continue;
        }
        for (i, line) in text.lines().enumerate() {
            for o in outside {
                if line.contains(o) {
                    let rel = f.strip_prefix(root()).unwrap_or(f);
                    found.push(format!("{}:{}: {o}", rel.display(), i + 1));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "paths outside the repository:\n{}",
        found.join("\n")
    );
}
