//! Issue 11, item 7: `tools/mitsuba_check.py` against Mitsuba 3, when the `mitsuba`
//! and `numpy` Python packages are importable (`pip install mitsuba numpy`); the test
//! says that it skipped otherwise. One hexagonal plate, lit from the side and seen
//! obliquely, at 256 samples per pixel in both renderers, without the ambient term
//! (which Mitsuba's sky occludes and snowfall's ambient does not): the RMSE between
//! snowfall's geometry renderer and Mitsuba over the plate's pixels is at most 1 % of
//! its mean radiance (measured: 0.82 %).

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

fn mitsuba_importable() -> bool {
    Command::new("python3")
        .args(["-c", "import mitsuba, numpy"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn a_plate_agrees_with_mitsuba_within_one_percent() {
    if !mitsuba_importable() {
        eprintln!("skipped: the Python packages mitsuba and numpy are not installed (pip install mitsuba numpy)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("snowfall-mitsuba-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("plate.toml");
    std::fs::write(&config, PLATE).unwrap();
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/mitsuba_check.py");
    let run = Command::new("python3")
        .arg(tool)
        .arg(&config)
        .args(["--spp", "256", "--no-ambient", "--tolerance", "0.01"])
        .args(["--snowfall", env!("CARGO_BIN_EXE_snowfall")])
        .arg("--out")
        .arg(dir.join("check"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&run.stdout);
    eprintln!("{out}{}", String::from_utf8_lossy(&run.stderr));
    assert!(
        run.status.success(),
        "snowfall and Mitsuba disagree:\n{out}"
    );
    assert!(out.contains("% of the mean"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
