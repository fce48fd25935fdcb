//! `snowfall inspect` as a user runs it: a row per prototype, method and level, the
//! basic type's bytes against `--orientations`, files on disk whose sizes are the
//! printed ones, and bad input that exits with code 2 and writes nothing.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// One snow prototype and the helix, every method, 16^3 (levels 0 to 4).
const HELIX: &str = r#"
[scene]
name = "inspect"
[snow]
count = 0
prototypes = 1
[texture]
method = ["isotropic", "basic", "improved"]
resolution = 16
[[object]]
shape = "helix"
size_mm = 8
"#;

const METHODS: [&str; 3] = ["isotropic", "basic", "improved"];

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-inspect", name)
}

fn config(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn inspect(config: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .arg("inspect")
        .arg(config)
        .args(extra)
        .output()
        .unwrap()
}

fn ok(config: &Path, extra: &[&str]) -> String {
    let out = inspect(config, extra);
    assert!(
        out.status.success(),
        "inspect failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[derive(Debug, Clone, PartialEq)]
struct TextureRow {
    /// The `--orientations` count of the row's section, if any.
    section: Option<u32>,
    proto: u32,
    method: String,
    level: u32,
    res: u32,
    orient: String,
    memory: usize,
    disk: usize,
}

#[derive(Debug)]
struct MeshRow {
    proto: u32,
    polygons: usize,
    obj: usize,
    mtl: Option<usize>,
}

fn num(s: &str) -> usize {
    s.replace(',', "")
        .parse()
        .unwrap_or_else(|_| panic!("not a number: {s}"))
}

/// The texture and polygon-model rows of `inspect`'s tables.
fn parse(stdout: &str) -> (Vec<TextureRow>, Vec<MeshRow>) {
    let (mut textures, mut meshes) = (Vec::new(), Vec::new());
    let mut table = "";
    let mut section = None;
    for line in stdout.lines() {
        if let Some(title) = line.strip_prefix("== ") {
            table = if title.starts_with("textures") {
                "textures"
            } else if title.starts_with("polygon models") {
                "meshes"
            } else {
                ""
            };
            section = title
                .split_once("basic with ")
                .and_then(|(_, rest)| rest.split(' ').next())
                .and_then(|n| n.parse::<u32>().ok());
            continue;
        }
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.is_empty() || t[0].parse::<u32>().is_err() {
            continue;
        }
        match table {
            "textures" => textures.push(TextureRow {
                section,
                proto: num(t[0]) as u32,
                method: t[2].to_string(),
                level: num(t[3]) as u32,
                res: num(t[4]) as u32,
                orient: t[5].to_string(),
                memory: num(t[7]),
                disk: num(t[8]),
            }),
            "meshes" => meshes.push(MeshRow {
                proto: num(t[0]) as u32,
                polygons: num(t[2]),
                obj: num(t[5]),
                mtl: (t[t.len() - 2] != "-").then(|| num(t[t.len() - 2])),
            }),
            _ => {}
        }
    }
    (textures, meshes)
}

#[test]
fn one_row_per_prototype_method_and_level_and_one_per_mesh() {
    let dir = temp("rows");
    let stdout = ok(&config(&dir, HELIX), &[]);
    let (rows, meshes) = parse(&stdout);
    let keys: BTreeSet<(u32, String, u32)> = rows
        .iter()
        .map(|r| (r.proto, r.method.clone(), r.level))
        .collect();
    assert_eq!(rows.len(), 2 * 3 * 5, "{stdout}");
    assert_eq!(keys.len(), rows.len(), "no row twice");
    for proto in 0..2 {
        for method in METHODS {
            for level in 0..5 {
                assert!(keys.contains(&(proto, method.to_string(), level)));
            }
        }
    }
    for r in &rows {
        assert_eq!(r.res, 16 >> r.level);
        assert_eq!(r.orient == "-", r.method == "isotropic", "{r:?}");
        if r.method == "basic" {
            assert_eq!(r.orient, "24", "the config's default count");
        }
        assert!(r.disk > 0 && r.memory > 0);
    }
    assert_eq!(meshes.len(), 2);
    assert_eq!(meshes[1].polygons, 96, "the helix's triangles");
    assert!(meshes[0].mtl.is_none() && meshes[1].mtl.is_some());
    let last = stdout.trim_end().lines().last().unwrap();
    assert!(last.starts_with("inspected 30 textures"), "{last}");
}

#[test]
fn basic_bytes_grow_with_the_orientation_count_and_improved_ones_do_not() {
    let dir = temp("orientations");
    let stdout = ok(&config(&dir, HELIX), &["--orientations", "4,8,16"]);
    let (rows, _) = parse(&stdout);
    assert_eq!(rows.len(), 3 * 2 * 3 * 5, "{stdout}");
    let by = |method: &str| -> BTreeMap<(u32, u32, u32), (usize, usize)> {
        rows.iter()
            .filter(|r| r.method == method)
            .map(|r| ((r.section.unwrap(), r.proto, r.level), (r.memory, r.disk)))
            .collect()
    };
    let (basic, improved) = (by("basic"), by("improved"));
    for proto in 0..2 {
        for level in 0..5 {
            for pick in [|b: (usize, usize)| b.0, |b: (usize, usize)| b.1] {
                let b = |o: u32| pick(basic[&(o, proto, level)]) as f64;
                let (b4, b8, b16) = (b(4), b(8), b(16));
                assert!(b4 < b8 && b8 < b16, "p{proto} l{level}: {b4} {b8} {b16}");
                // Linear in the count where the density spheres dominate (the
                // shading points, whose number also depends on the count, weigh
                // more on the levels of a few voxels): 8 -> 16 adds twice what
                // 4 -> 8 adds.
                let ratio = (b16 - b8) / (b8 - b4);
                if level <= 1 {
                    assert!((ratio - 2.0).abs() < 0.25, "p{proto} l{level}: {ratio}");
                }
                let i = |o: u32| pick(improved[&(o, proto, level)]);
                assert!(i(4) == i(8) && i(8) == i(16));
            }
        }
    }
    for r in rows.iter().filter(|r| r.method == "basic") {
        assert_eq!(r.orient, r.section.unwrap().to_string());
    }
}

#[test]
fn written_files_have_the_printed_sizes_and_decode() {
    let dir = temp("write");
    let out = dir.join("files");
    let stdout = ok(
        &config(&dir, HELIX),
        &[
            "--orientations",
            "4,8",
            "--levels",
            "1..4",
            "--write",
            out.to_str().unwrap(),
        ],
    );
    let (rows, meshes) = parse(&stdout);
    assert_eq!(rows.len(), 2 * 2 * 3 * 3);
    let mut expected = BTreeSet::new();
    for r in &rows {
        let o = match (r.method.as_str(), r.section) {
            ("basic", Some(o)) => format!("_o{o}"),
            _ => String::new(),
        };
        let name = format!("p{}_{}_l{}{o}.snowtex", r.proto, r.method, r.level);
        let path = out.join(&name);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(bytes.len(), r.disk, "{name}");
        let t = snowfall::texture::encode::decode(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.level(), r.level);
        assert_eq!(t.resolution() - 2 * t.halo(), r.res);
        assert_eq!(t.bytes(), r.memory, "{name}: the decoded level's memory");
        expected.insert(name);
    }
    for m in &meshes {
        let obj = out.join(format!("p{}.obj", m.proto));
        assert_eq!(std::fs::metadata(&obj).unwrap().len() as usize, m.obj);
        if let Some(mtl) = m.mtl {
            expected.insert(format!("p{}.mtl", m.proto));
            let path = out.join(format!("p{}.mtl", m.proto));
            assert_eq!(std::fs::metadata(&path).unwrap().len() as usize, mtl);
        }
        expected.insert(format!("p{}.obj", m.proto));
    }
    let found: BTreeSet<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(found, expected, "exactly the files of the rows");
    // The helix's OBJ reads back as a mesh prototype of the same triangles.
    let model = snowfall::flake::obj::load_obj(&out.join("p1.obj")).unwrap();
    assert_eq!(model.mesh.polygons.len(), 96);
    assert_eq!(model.materials.len(), 1);
}

/// Runs `inspect` on a broken input: exit code 2, one line naming `expect`, and no
/// `--write` folder.
fn assert_rejected(name: &str, config_text: Option<&str>, extra: &[&str], expect: &[&str]) {
    let dir = temp(name);
    let config = match config_text {
        Some(t) => config(&dir, t),
        None => dir.join("missing.toml"),
    };
    let out = dir.join("out");
    let mut args: Vec<&str> = extra.to_vec();
    let write = out.to_str().unwrap().to_string();
    args.extend(["--write", write.as_str()]);
    let run = inspect(&config, &args);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{expect:?}: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for e in expect {
        assert!(stderr.contains(e), "message lacks '{e}': {stderr}");
    }
    assert!(run.stdout.is_empty(), "no table on error");
    assert!(!out.exists(), "nothing written for {expect:?}");
}

#[test]
fn bad_input_exits_2_with_one_line_and_writes_nothing() {
    let h = Some(HELIX);
    assert_rejected(
        "o0",
        h,
        &["--orientations", "0"],
        &["--orientations", "8192"],
    );
    assert_rejected(
        "o-big",
        h,
        &["--orientations", "4,9000"],
        &["--orientations"],
    );
    assert_rejected("o-text", h, &["--orientations", "4,x"], &["--orientations"]);
    assert_rejected(
        "o-twice",
        h,
        &["--orientations", "4,4"],
        &["--orientations", "twice"],
    );
    assert_rejected(
        "o-no-basic",
        Some("[snow]\nprototypes = 1\n[texture]\nresolution = 16"),
        &["--orientations", "4"],
        &["--orientations", "basic"],
    );
    assert_rejected("levels", h, &["--levels", "3..9"], &["--levels", "0 to 4"]);
    assert_rejected("missing", None, &[], &["missing.toml"]);
    assert_rejected(
        "bad-key",
        Some("[texture]\nresolution = 3"),
        &[],
        &["scene.toml", "texture.resolution"],
    );
    // Too much memory for a method listed second, or for an --orientations count.
    assert_rejected(
        "memory-second",
        Some("[texture]\nmethod = [\"improved\", \"basic\"]\nresolution = 256\norientations = 8192\n[snow]\nprototypes = 64\ncount = 0"),
        &[],
        &["scene.toml", "texture.orientations", "GiB"],
    );
    assert_rejected(
        "memory-override",
        Some("[texture]\nmethod = [\"improved\", \"basic\"]\nresolution = 256\n[snow]\nprototypes = 64\ncount = 0"),
        &["--orientations", "8,8192"],
        &["texture.orientations", "GiB", "--orientations 8192"],
    );
    // `--write` naming a file.
    let dir = temp("write-file");
    let file = dir.join("taken");
    std::fs::write(&file, "x").unwrap();
    let run = inspect(&config(&dir, HELIX), &["--write", file.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--write"));
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

#[test]
fn help_explains_every_flag() {
    let run = Command::new(env!("CARGO_BIN_EXE_snowfall"))
        .args(["inspect", "--help"])
        .output()
        .unwrap();
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    for flag in ["--orientations", "--levels", "--write", "A..B", "snowtex"] {
        assert!(text.contains(flag), "help lacks {flag}:\n{text}");
    }
}
