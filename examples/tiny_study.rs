//! Run a tiny study from code: two texture methods and the geometry renderer at 1 and
//! 4 samples per pixel, against a 16-sample geometry reference, on a 48 x 27 scene.
//! The results (points.csv, plots, report.md) go to a folder in the temp directory.
//!
//! ```sh
//! cargo run --release --example tiny_study
//! ```

use snowfall::{load_study, run_study, StudyOptions};

const SCENE: &str = r#"
[output]
width = 48
height = 27
frames = 2
[camera]
fov_deg = 20
far = 3
[snow]
count = 60
prototypes = 2
[texture]
resolution = 16
"#;

/// A study file: which scene, which frames, and the axes to sweep (docs/studies.md).
const STUDY: &str = r#"
[study]
name = "tiny"
scene = "scene.toml"
frames = "0..2"
repeats = 1
[reference]
spp = 16
[sweep]
method = ["isotropic", "improved"]
geometry_spp = [1, 4]
"#;

fn main() -> snowfall::Result<()> {
    let dir = std::env::temp_dir().join("snowfall-example-study");
    std::fs::create_dir_all(&dir).map_err(|e| snowfall::Error::io(&dir, &e))?;
    for (name, text) in [("scene.toml", SCENE), ("study.toml", STUDY)] {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| snowfall::Error::io(&path, &e))?;
    }
    // The study file and its scene, checked; every point's scene is built before any
    // file is written.
    let study = load_study(&dir.join("study.toml"))?;
    let outcome = run_study(
        &study,
        &StudyOptions {
            out_dir: dir.join("out"),
            progress: false,
            fresh: true,
            farm: None,
        },
    )?;
    println!("{}", outcome.summary());
    for p in &outcome.results {
        println!(
            "{:<40} rmse per flake pixel {:.4}",
            p.label, p.metrics.rmse_flake
        );
    }
    assert!(dir.join("out/report.md").is_file());
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        super::main().expect("the tiny_study example");
    }
}
