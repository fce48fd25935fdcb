//! Issue 13, items 7 and 8: `--set KEY=VALUE` on `render`, `export` and `inspect`,
//! checked like the key in the file and part of the scene hash; and the same mistake
//! giving the same exit code (and no output) from every subcommand.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("snowfall-over", name)
}

fn snowfall(args: &[&str]) -> Output {
    common::snowfall(args)
}

fn small(dir: &Path) -> String {
    let path = dir.join("small.toml");
    std::fs::write(&path, common::SMALL).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn set_overrides_a_key_and_is_validated_like_the_key_in_the_file() {
    let dir = temp_dir("set");
    let c = small(&dir);
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let run = snowfall(&[
        "render",
        &c,
        "--out",
        o,
        "--frames",
        "0",
        "--quiet",
        "--set",
        "output.width=32",
        "--set",
        "texture.method=improved",
        "--set",
        "camera.fov_deg = 14",
        "--set",
        "scene.seed=7",
        "--set",
        "output.pattern=f.####.png",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let img = image::open(out.join("f.0000.png")).unwrap();
    assert_eq!((img.width(), img.height()), (32, 48));
    // The same frame as a file that says so.
    let edited = dir.join("edited.toml");
    let text = common::edit(
        common::SMALL,
        &[
            ("output", "width = 32\npattern = \"f.####.png\""),
            ("texture", "method = \"improved\""),
            ("camera", "fov_deg = 14"),
            ("scene", "seed = 7"),
        ],
    );
    std::fs::write(&edited, text).unwrap();
    let out2 = dir.join("out2");
    let run = snowfall(&[
        "render",
        edited.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
        "--frames",
        "0",
        "--quiet",
    ]);
    assert!(run.status.success());
    assert_eq!(
        std::fs::read(out.join("f.0000.png")).unwrap(),
        std::fs::read(out2.join("f.0000.png")).unwrap()
    );
    // The hash is the overridden scene's: the file's scene is another one here.
    let run = snowfall(&[
        "render", &c, "--out", o, "--frames", "0", "--resume", "--quiet",
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("another scene"));
    // Bad overrides: one line naming --set and the key, exit 2, nothing written.
    let fresh = dir.join("fresh");
    let f = fresh.to_str().unwrap();
    for (set, says) in [
        (
            "output.widht=32",
            "--set output.widht: unknown key; did you mean `width`?",
        ),
        (
            "outptu.width=32",
            "--set outptu.width: unknown section; did you mean `output`?",
        ),
        ("output.width=0", "--set output.width: 0 is out of range"),
        ("texture.method=improvd", "--set texture.method:"),
        ("output.width", "--set: \"output.width\" has no `=`"),
        ("camera.position=[1, 2", "is not TOML"),
        ("output.width.x=1", "not a table"),
    ] {
        for sub in [
            &["render", &c, "--out", f][..],
            &["export", &c, "--frame", "0", "--out", f],
            &["inspect", &c, "--levels", "4", "--write", f],
        ] {
            let mut args = sub.to_vec();
            args.extend(["--set", set]);
            let run = snowfall(&args);
            let err = String::from_utf8_lossy(&run.stderr);
            assert_eq!(run.status.code(), Some(2), "{sub:?} {set}: {err}");
            assert_eq!(err.lines().count(), 1, "{err}");
            assert!(err.contains(says), "{sub:?} {set}: {err}");
            assert!(!fresh.exists(), "{sub:?} {set}: nothing written");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_same_mistake_gets_the_same_exit_code_from_every_subcommand() {
    let dir = temp_dir("codes");
    let c = small(&dir);
    let file = dir.join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let under = file.join("sub");
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        format!(
            "[study]\nscene = {:?}\nframes = \"0\"\n[reference]\nspp = 4\n[sweep]\nmethod = [\"isotropic\"]\n",
            c
        ),
    )
    .unwrap();
    let s = study.to_str().unwrap();
    // Each subcommand with its folder flag set to `dest`.
    let with_dest = |dest: &str| -> Vec<Vec<String>> {
        [
            vec!["render", &c, "--frames", "0", "--out", dest],
            vec!["export", &c, "--frame", "0", "--out", dest],
            vec!["inspect", &c, "--levels", "4", "--write", dest],
            vec!["study", s, "--out", dest],
        ]
        .into_iter()
        .map(|v| v.into_iter().map(String::from).collect())
        .collect()
    };
    let code = |args: &[String]| {
        let run = Command::new(env!("CARGO_BIN_EXE_snowfall"))
            .args(args)
            .output()
            .unwrap();
        (
            run.status.code(),
            String::from_utf8_lossy(&run.stderr).into_owned(),
        )
    };
    // A folder flag that names a file, or a path under one: bad input, exit 2.
    for dest in [file.to_str().unwrap(), under.to_str().unwrap()] {
        for args in with_dest(dest) {
            let (code, err) = code(&args);
            assert_eq!(code, Some(2), "{args:?}: {err}");
            assert!(err.contains("is not a folder"), "{args:?}: {err}");
        }
    }
    // A config that does not exist: exit 2.
    for args in [
        vec!["render", "nope.toml"],
        vec!["export", "nope.toml", "--frame", "0", "--out", "x"],
        vec!["inspect", "nope.toml"],
        vec!["study", "nope.toml"],
    ] {
        let args: Vec<String> = args.into_iter().map(String::from).collect();
        let (code, err) = code(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
    }
    // An unknown flag: exit 2 from the argument parser.
    for sub in ["render", "export", "inspect", "study"] {
        let args = vec![sub.to_string(), c.clone(), "--no-such-flag".into()];
        assert_eq!(code(&args).0, Some(2), "{sub}");
    }
    // A folder that takes no new file (under /proc): found before anything runs,
    // exit 2 naming the flag (exit 1 stays for failures while running).
    let proc_dest = "/proc/snowfall-cannot-make-this";
    for args in with_dest(proc_dest) {
        let (code, err) = code(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains("cannot be written in"), "{args:?}: {err}");
    }
    // --help documents the codes, for every subcommand.
    for sub in ["render", "export", "inspect", "study", "select", "preview"] {
        let run = snowfall(&[sub, "--help"]);
        let help = String::from_utf8_lossy(&run.stdout);
        for line in ["0  done", "1  a failure while running", "2  bad input"] {
            assert!(help.contains(line), "{sub} --help lacks {line:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
