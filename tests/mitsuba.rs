//! Issue 11, item 7: `tools/mitsuba_check.py` against Mitsuba 3, when the `mitsuba`
//! and `numpy` Python packages are importable (`pip install mitsuba numpy`); each
//! test says that it skipped otherwise. Both at 256 samples per pixel in both
//! renderers, without the ambient term (which Mitsuba's sky occludes and snowfall's
//! ambient does not), over the pixels a flake covers (docs/testing.md, "Against
//! Mitsuba 3", has the table):
//! - one hexagonal plate, lit from the side and seen obliquely: the RMSE between
//!   snowfall's geometry renderer and Mitsuba is at most 1 % of the mean radiance;
//! - one aggregate that shadows itself, 160 x 160: at most 2.5 %, the noise of the
//!   two renderers' 256 samples on its thin arms (Mitsuba against itself with another
//!   seed: about 1.7 %); before the fixes of issue 11, item 7 it was 17.9 %.

use std::path::Path;
use std::process::Command;

const PLATE: &str = r#"
[output]
width = 96
height = 96
frames = 1
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 20
near = 0.01
far = 10
[snow]
count = 0
prototypes = 1
mix = { plate = 1 }
[snow.plate]
sectored = 0
rim = 0
[light]
direction = [-0.3, -0.5, 0.8]
intensity = 1.0
ambient = 0.25
[[object]]
shape = "flake"
position = [0.004, 0.002, 0.05]
rotation_deg = [30, 20, 0]
"#;

const AGGREGATE: &str = r#"
[output]
width = 160
height = 160
frames = 1
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 20
near = 0.01
far = 10
[snow]
count = 0
prototypes = 1
mix = { aggregate = 1 }
[light]
direction = [-0.3, -0.5, 0.8]
intensity = 1.0
ambient = 0.25
[[object]]
shape = "flake"
position = [0.0, 0.0, 0.03]
rotation_deg = [30, 20, 0]
"#;

fn mitsuba_importable() -> bool {
    Command::new("python3")
        .args(["-c", "import mitsuba, numpy"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Runs the tool on `scene` at 256 spp without the ambient term; panics unless the
/// RMSE is at most `tolerance` of the mean flake radiance.
fn check(name: &str, scene: &str, tolerance: f64) {
    if !mitsuba_importable() {
        // CI installs them and sets SNOWFALL_REQUIRE_MITSUBA: there the peer check
        // must run, not skip.
        assert!(
            std::env::var_os("SNOWFALL_REQUIRE_MITSUBA").is_none(),
            "SNOWFALL_REQUIRE_MITSUBA is set but python3 cannot import mitsuba and numpy"
        );
        eprintln!("skipped: the Python packages mitsuba and numpy are not installed (pip install mitsuba numpy)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("snowfall-mitsuba-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join(format!("{name}.toml"));
    std::fs::write(&config, scene).unwrap();
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/mitsuba_check.py");
    let run = Command::new("python3")
        .arg(tool)
        .arg(&config)
        .args(["--spp", "256", "--no-ambient", "--tolerance"])
        .arg(tolerance.to_string())
        .args(["--snowfall", env!("CARGO_BIN_EXE_snowfall")])
        .arg("--out")
        .arg(dir.join("check"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&run.stdout);
    eprintln!("{out}{}", String::from_utf8_lossy(&run.stderr));
    assert!(
        run.status.success(),
        "snowfall and Mitsuba disagree by more than {tolerance}:\n{out}"
    );
    assert!(out.contains("% of the mean"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_plate_agrees_with_mitsuba_within_one_percent() {
    check("plate", PLATE, 0.01);
}

#[test]
fn a_self_shadowing_aggregate_agrees_with_mitsuba_within_the_noise() {
    check("aggregate", AGGREGATE, 0.025);
}
