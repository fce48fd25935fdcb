//! The texture memory budget (`texture.memory_budget_mib`): a scene whose textures
//! could exceed it is refused when the scene is built, before any texture exists,
//! with a message naming the key; within it the scene builds and renders.

mod common;

use snowfall::config;
use snowfall::scene::Scene;

fn scene_error(edits: &[(&str, &str)]) -> Option<snowfall::error::Error> {
    Scene::new(&common::small_with(edits)).err()
}

#[test]
fn a_budget_too_small_for_the_resolution_is_refused_before_any_texture() {
    // 32^3 dense at 29 bytes per voxel is 0.9 MiB per prototype, 3 prototypes.
    let e = scene_error(&[("texture", "memory_budget_mib = 2")]).expect("refused");
    let m = e.to_string();
    assert_eq!(e.exit_code(), 2);
    assert!(
        m.contains("texture.resolution") && m.contains("2 MiB"),
        "{m}"
    );
    assert!(scene_error(&[("texture", "memory_budget_mib = 3")]).is_none());
    // The anisotropic methods are bounded by their counted cut: 1 MiB is too little
    // for the improved type at 128^3, the default is not.
    let e = scene_error(&[(
        "texture",
        "method = \"improved\"\nresolution = 128\nmemory_budget_mib = 1",
    )])
    .expect("refused");
    assert!(e.to_string().contains("texture memory budget"), "{e}");
    assert!(scene_error(&[("texture", "method = \"improved\"\nresolution = 128")]).is_none());
    // The geometry renderer builds no texture and needs no budget.
    assert!(scene_error(&[
        ("texture", "memory_budget_mib = 1"),
        ("render", "renderer = \"geometry\""),
    ])
    .is_none());
}

#[test]
fn the_budget_key_is_checked() {
    for bad in ["0", "-5", "2000000", "\"lots\"", "1.5"] {
        let text = common::edit(
            common::SMALL,
            &[("texture", &format!("memory_budget_mib = {bad}"))],
        );
        let e = config::parse(&text, std::path::Path::new("b.toml")).unwrap_err();
        assert!(
            e.to_string().contains("texture.memory_budget_mib"),
            "{bad}: {e}"
        );
        assert_eq!(e.exit_code(), 2);
    }
}

#[test]
fn the_memory_budget_flag_overrides_the_key_and_is_checked() {
    let dir = common::temp_dir("snowfall-budget", "flag");
    let config = dir.join("scene.toml");
    std::fs::write(&config, common::SMALL).unwrap();
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_snowfall"))
            .arg("render")
            .arg(&config)
            .arg("--out")
            .arg(dir.join("out"))
            .args(["--frames", "0", "--quiet"])
            .args(extra)
            .output()
            .unwrap()
    };
    let small = run(&["--memory-budget", "2"]);
    assert_eq!(small.status.code(), Some(2));
    let err = String::from_utf8_lossy(&small.stderr);
    assert!(
        err.contains("texture.resolution") && err.contains("2 MiB"),
        "{err}"
    );
    assert!(!dir.join("out").exists(), "output written");
    for bad in ["0", "x", "2000000"] {
        let r = run(&["--memory-budget", bad]);
        assert_eq!(r.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&r.stderr).contains("--memory-budget"));
    }
    assert!(run(&["--memory-budget", "64"]).status.success());
    // The budget changes no image: a resume with another budget keeps the frames.
    assert!(run(&["--memory-budget", "128", "--resume"])
        .status
        .success());
}
