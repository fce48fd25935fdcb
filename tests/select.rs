//! `snowfall select` end to end: a sweep run on two scenes, chosen on one frame range
//! and scored on others (every setting scored, each choice the best on train, a
//! rerun keeps every point and writes the same CSV), and bad selection files exit 2
//! naming the key and writing nothing.

mod common;

use std::path::PathBuf;
use std::process::Command;

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-select", name)
}

fn select(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .arg("select")
        .args(args)
        .output()
        .unwrap()
}

/// The study tests' tiny scene, at gamma 2.
fn scene() -> String {
    common::edit(common::TINY_STUDY_SCENE, &[("shading", "gamma = 2.0")])
}

const SELECT: &str = r#"
[select]
name = "tiny"
baseline_spp = 4
[reference]
spp = 16
[sweep]
method = ["isotropic", "improved"]
gamma = [0.5, 2.0]
geometry_spp = [4]
[[scene]]
name = "a"
scene = "scene.toml"
train = "0..2"
test = "2..4"
[[scene]]
name = "b"
scene = "scene.toml"
base = { camera = { far = 0.6 }, snow = { count = 80 } }
test = "0..2"
"#;

fn columns(line: &str) -> Vec<String> {
    line.split(',')
        .map(|c| c.trim_matches('"').to_string())
        .collect()
}

#[test]
fn a_selection_scores_every_setting_and_chooses_the_best_on_train() {
    let dir = temp("run");
    std::fs::write(dir.join("scene.toml"), scene()).unwrap();
    std::fs::write(dir.join("select.toml"), SELECT).unwrap();
    let out = dir.join("out");
    let args = [
        dir.join("select.toml").into_os_string(),
        "--out".into(),
        out.clone().into_os_string(),
    ];
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    let run = select(&args);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    // Every study is a study folder of its own, with its report.
    for s in ["a-train", "a-test", "b-test"] {
        assert!(out.join(s).join("points.csv").is_file(), "{s}");
        assert!(out.join(s).join("report.md").is_file(), "{s}");
    }
    let csv = std::fs::read_to_string(out.join("selection.csv")).unwrap();
    let mut lines = csv.lines();
    let head = columns(lines.next().unwrap());
    let rows: Vec<Vec<String>> = lines.map(columns).collect();
    // Every texture setting: 2 methods x 2 gammas, each scored on train and test.
    assert_eq!(rows.len(), 4, "{csv}");
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    for name in [
        "rmse_flake_train",
        "rmse_flake_test",
        "time_train",
        "b-test:rmse_flake",
    ] {
        for r in &rows {
            let v: f64 = r[col(name)].parse().unwrap();
            assert!(v.is_finite() && v > 0.0, "{name} = {v} in {csv}");
        }
    }
    // The scores are geometric means of the error over the baseline's: with one train
    // study, the train score is the error there over geometry 4 spp's.
    let a_train = std::fs::read_to_string(out.join("a-train").join("points.csv")).unwrap();
    let mut a = a_train.lines();
    let ahead = columns(a.next().unwrap());
    let arows: Vec<Vec<String>> = a.map(columns).collect();
    let acol = |n: &str| ahead.iter().position(|h| h == n).unwrap();
    let geo: f64 = arows
        .iter()
        .find(|r| r[acol("label")] == "geometry spp=4")
        .unwrap()[acol("rmse_flake")]
    .parse()
    .unwrap();
    for r in &rows {
        let point = arows.iter().find(|p| p[acol("label")] == r[0]).unwrap();
        let e: f64 = point[acol("rmse_flake")].parse().unwrap();
        let score: f64 = r[col("rmse_flake_train")].parse().unwrap();
        assert!(
            (score - e / geo).abs() <= 1e-4 * score,
            "{} {score} {}",
            r[0],
            e / geo
        );
    }
    // Each method's choice is its best train score.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for method in ["isotropic", "improved"] {
        let best = rows
            .iter()
            .filter(|r| r[1] == method)
            .min_by(|x, y| {
                let a: f64 = x[col("rmse_flake_train")].parse().unwrap();
                let b: f64 = y[col("rmse_flake_train")].parse().unwrap();
                a.total_cmp(&b)
            })
            .unwrap();
        let line = format!("| {method} | {} |", best[0]);
        assert!(report.contains(&line), "{line} not in {report}");
    }
    assert!(report.contains("| any method |"), "{report}");
    assert!(err.contains("rmse_flake_4x4 any method:"), "{err}");
    // The scene as shipped is gamma 2: its train score is that point's.
    let shipped = rows.iter().find(|r| r[0] == "isotropic gamma=2").unwrap();
    let s: f64 = shipped[col("rmse_flake_train")].parse().unwrap();
    assert!(
        report.contains(&format!("{s:.3} / ")),
        "{s:.3} not in {report}"
    );

    // A rerun keeps every point and writes the same selection.
    let again = select(&args);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert!(err.contains("0 point(s) measured now"), "{err}");
    assert_eq!(
        csv,
        std::fs::read_to_string(out.join("selection.csv")).unwrap()
    );
}

#[test]
fn bad_selection_files_exit_2_name_the_key_and_write_nothing() {
    let dir = temp("bad");
    std::fs::write(dir.join("scene.toml"), scene()).unwrap();
    let scene =
        "[[scene]]\nname = \"a\"\nscene = \"scene.toml\"\ntrain = \"0..2\"\ntest = \"2..4\"\n";
    let sweep = "[sweep]\nmethod = [\"isotropic\"]\ngeometry_spp = [4]\n";
    let cases: Vec<(String, &str)> = vec![
        (format!("[select]\nerors = []\n{sweep}{scene}"), "did you mean `errors`"),
        (
            format!("[select]\nbaseline_spp = 16\n{sweep}{scene}"),
            "select.baseline_spp",
        ),
        (
            format!("[select]\nmax_time_ratio = 0.5\n{sweep}{scene}"),
            "select.max_time_ratio",
        ),
        (format!("[select]\n{sweep}"), "[[scene]]"),
        (
            format!("{sweep}[[scene]]\nscene = \"missing.toml\"\ntrain = \"0\"\ntest = \"1\"\n"),
            "scene[0].scene",
        ),
        (
            format!("{sweep}{scene}[[scene]]\nname = \"b\"\nscene = \"scene.toml\"\ntest = \"0..9\"\n"),
            "scene[1].test",
        ),
        (
            format!("{sweep}[[scene]]\nname = \"a\"\nscene = \"scene.toml\"\n"),
            "scene[0].train",
        ),
        (format!("{sweep}{scene}{scene}"), "scene[1].name"),
        (
            format!("{sweep}[[scene]]\nscene = \"scene.toml\"\ntrain = \"0\"\n"),
            "no [[scene]] has test frames",
        ),
        (
            format!("{sweep}[[scene]]\nscene = \"scene.toml\"\ntrain = \"0\"\ntest = \"1\"\nbase = {{ camera = {{ fov_deg = 0 }} }}\n"),
            "scene[0].base",
        ),
        (
            format!("[sweep]\nmethod = [\"isotropc\"]\n{scene}"),
            "sweep.method[0]",
        ),
        (format!("[reference]\nspp = 1\n{sweep}{scene}"), "reference.spp"),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = dir.join(format!("out{i}"));
        let run = select(&[path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(expect), "{text}: expected {expect:?} in {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "{text}: output written");
    }
}
