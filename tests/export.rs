//! `snowfall export` as a user runs it: the meshes are the frame's flakes at their
//! true size in world metres (area, placement, names), an exported flake read back as
//! an OBJ object renders as the original, bad input exits with 2 and writes nothing,
//! and the bytes do not change from one run to the next.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::DVec3;
use snowfall::config::{self, Renderer};
use snowfall::render::render_one;
use snowfall::scene::{PrepareTimes, Scene};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
}

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-export", name)
}

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn export(config: &Path, out: &Path, extra: &[&str]) -> Output {
    let run = bin()
        .arg("export")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "export failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

/// The scene of `config` as the exporter builds it (geometry renderer, no textures).
fn scene_of(config: &Path) -> Scene {
    let mut desc = config::load(config).unwrap_or_else(|e| panic!("{e}"));
    desc.render.renderer = Renderer::Geometry;
    Scene::new(&desc).unwrap_or_else(|e| panic!("{e}"))
}

/// Area of a polygon (Newell), f64.
fn area(corners: &[DVec3]) -> f64 {
    let mut a = DVec3::ZERO;
    for k in 1..corners.len().saturating_sub(1) {
        a += (corners[k] - corners[0]).cross(corners[k + 1] - corners[0]);
    }
    0.5 * a.length()
}

/// One object of an exported mesh: its name (flake id), vertices and polygons.
#[derive(Debug, Default)]
struct Object {
    flake: u32,
    vertices: Vec<DVec3>,
    polygons: Vec<Vec<DVec3>>,
}

/// The objects of an exported OBJ file, read in f64.
fn read_obj(path: &Path) -> Vec<Object> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut all: Vec<DVec3> = Vec::new();
    let mut objects: Vec<Object> = Vec::new();
    for line in text.lines() {
        let mut t = line.split_whitespace();
        match t.next() {
            Some("o") => {
                let name = t.next().unwrap();
                let id = name.strip_prefix("flake_").unwrap().parse().unwrap();
                objects.push(Object {
                    flake: id,
                    ..Default::default()
                });
            }
            Some("v") => {
                let v: Vec<f64> = t.map(|x| x.parse().unwrap()).collect();
                let v = DVec3::new(v[0], v[1], v[2]);
                all.push(v);
                objects.last_mut().unwrap().vertices.push(v);
            }
            Some("f") => {
                let corners = t
                    .map(|i| all[i.parse::<usize>().unwrap() - 1])
                    .collect::<Vec<_>>();
                objects.last_mut().unwrap().polygons.push(corners);
            }
            _ => {}
        }
    }
    objects
}

/// The objects of an exported binary PLY file (faces grouped by their `flake`).
fn read_ply(path: &Path) -> Vec<Object> {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let at = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&bytes[..at]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    let count = |element: &str| -> usize {
        let line = header
            .lines()
            .find(|l| l.starts_with(&format!("element {element} ")))
            .unwrap();
        line.rsplit(' ').next().unwrap().parse().unwrap()
    };
    let (nv, nf) = (count("vertex"), count("face"));
    let mut pos = at;
    let mut take = |n: usize| {
        let s = &bytes[pos..pos + n];
        pos += n;
        s
    };
    let f64_of = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap());
    let u32_of = |b: &[u8]| u32::from_le_bytes(b.try_into().unwrap());
    let vertices: Vec<DVec3> = (0..nv)
        .map(|_| {
            let b = take(24);
            DVec3::new(f64_of(&b[0..8]), f64_of(&b[8..16]), f64_of(&b[16..24]))
        })
        .collect();
    let mut objects: Vec<Object> = Vec::new();
    for _ in 0..nf {
        let n = take(1)[0] as usize;
        let corners: Vec<DVec3> = (0..n).map(|_| vertices[u32_of(take(4)) as usize]).collect();
        let _colours = take(3 + 8 * 4);
        let flake = u32_of(take(4));
        if objects.last().is_none_or(|o| o.flake != flake) {
            objects.push(Object {
                flake,
                ..Default::default()
            });
        }
        objects.last_mut().unwrap().polygons.push(corners);
    }
    assert_eq!(pos, bytes.len(), "nothing after the faces");
    objects
}

/// SMALL with the camera far from the origin, and a placed flake.
fn small_far_away() -> String {
    let text = common::edit(
        common::SMALL,
        &[(
            "camera",
            "position = [1200.5, 30.25, -4000.0]\ntarget = [1200.5, 30.25, -3999.0]",
        )],
    );
    format!(
        "{text}\n[[object]]\nshape = \"flake\"\nprototype = 2\nposition = [1200.51, 30.25, -3999.7]\nrotation_deg = [20, 30, 40]\n"
    )
}

#[test]
fn the_meshes_are_the_frames_flakes_at_true_size_in_world_metres() {
    let dir = temp("area");
    let config = write_config(&dir, &small_far_away());
    let scene = scene_of(&config);
    let frame = scene.prepare(3, Default::default(), &mut PrepareTimes::default());
    assert!(
        frame.instances.len() > 20,
        "{} flakes",
        frame.instances.len()
    );
    let expected: f64 = frame
        .instances
        .iter()
        .map(|i| {
            let mesh = &scene.prototypes[i.prototype as usize].mesh;
            let a: f64 = mesh
                .polygons
                .iter()
                .map(|p| area(&p.verts.iter().map(|v| v.as_dvec3()).collect::<Vec<_>>()))
                .sum();
            a * 1e-6
        })
        .sum();
    let camera = scene.desc.camera.position.as_dvec3();
    for format in ["obj", "ply"] {
        let out = dir.join(format);
        let run = export(&config, &out, &["--frame", "3", "--format", format]);
        let objects = if format == "obj" {
            read_obj(&out.join("flakes.obj"))
        } else {
            read_ply(&out.join("flakes.ply"))
        };
        // Step 1: one object per instance, in order, named by its flake id.
        let ids: Vec<u32> = objects.iter().map(|o| o.flake).collect();
        let want: Vec<u32> = frame.instances.iter().map(|i| i.flake).collect();
        assert_eq!(ids, want, "{format}");
        // Step 2: the total area, mm^2 to m^2.
        let got: f64 = objects
            .iter()
            .flat_map(|o| o.polygons.iter())
            .map(|p| area(p))
            .sum();
        let rel = (got - expected).abs() / expected;
        eprintln!(
            "{format}: {} flakes, area {got:.6e} m^2, relative error {rel:.2e}",
            objects.len()
        );
        assert!(
            rel < 1e-5,
            "{format}: area {got} m^2 against {expected} (rel {rel:.2e})"
        );
        // Step 3: every corner within its prototype's radius of the flake's centre.
        for (o, inst) in objects.iter().zip(&frame.instances) {
            let centre = camera + inst.bounds.center().as_dvec3();
            let radius = scene.prototypes[inst.prototype as usize].mesh.radius() as f64 * 1e-3;
            let proto = &scene.prototypes[inst.prototype as usize].mesh;
            assert_eq!(o.polygons.len(), proto.polygons.len());
            for c in o.polygons.iter().flatten() {
                let d = (*c - centre).length();
                assert!(
                    d <= radius * (1.0 + 1e-4) + 1e-6,
                    "{d} m from the centre, radius {radius}"
                );
            }
        }
        // Step 4: the summary and scene.json.
        let stderr = String::from_utf8_lossy(&run.stderr);
        for part in [
            "exported frame 3",
            "flakes:",
            "triangles",
            "files:",
            "phases:",
            "meshes",
        ] {
            assert!(stderr.contains(part), "summary lacks '{part}':\n{stderr}");
        }
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
        assert_eq!(json["frame"], 3);
        assert_eq!(json["mesh"]["file"], format!("flakes.{format}"));
        assert_eq!(json["mesh"]["flakes"], frame.instances.len());
        let triangles: usize = frame
            .instances
            .iter()
            .flat_map(|i| scene.prototypes[i.prototype as usize].mesh.polygons.iter())
            .map(|p| p.verts.len() - 2)
            .sum();
        assert_eq!(json["mesh"]["triangles"], triangles);
        assert!((json["time_s"].as_f64().unwrap() - 3.0 / 12.0).abs() < 1e-12);
        assert_eq!(json["camera"]["position"][0].as_f64().unwrap(), 1200.5);
        let d: Vec<f64> = (0..3)
            .map(|k| json["light"]["direction"][k].as_f64().unwrap())
            .collect();
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!(
            (len - 1.0).abs() < 1e-6 && d[1] < 0.0,
            "light travels down: {d:?}"
        );
    }
}

/// Root-mean-square difference of two films over all channels.
fn rmse(a: &snowfall::film::Film, b: &snowfall::film::Film) -> f32 {
    let sum: f32 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (*p - *q).length_squared())
        .sum();
    (sum / (3 * a.pixels.len()) as f32).sqrt()
}

const ONE_FLAKE: &str = r#"
[output]
width = 64
height = 48
frames = 2
fps = 10
[render]
renderer = "geometry"
spp = 4
[camera]
position = [0.5, 1.0, -0.25]
target = [0.5, 1.0, 0.75]
fov_deg = 2.5
[snow]
density = 0
prototypes = 3
size_mm = [4.0, 5.0]
[snow.mix]
dendrite = 1
"#;

#[test]
fn an_exported_flake_read_back_as_an_obj_object_renders_the_same() {
    let dir = temp("reimport");
    let original = format!(
        "{ONE_FLAKE}\n[[object]]\nshape = \"flake\"\nprototype = 2\nposition = [0.5006, 0.9997, -0.05]\nrotation_deg = [35, 20, 10]\n"
    );
    let config = write_config(&dir, &original);
    let out = dir.join("export");
    export(&config, &out, &["--frame", "0", "--quiet"]);
    let obj = out.join("flakes.obj");

    // Step 1: place the mesh where the reader's centring and scaling put it back.
    let model = snowfall::flake::obj::load_obj(&obj).unwrap_or_else(|e| panic!("{e}"));
    let bounds = snowfall::math::Bounds::from_points(
        model
            .mesh
            .polygons
            .iter()
            .flat_map(|p| p.verts.iter().copied()),
    );
    let size_mm = bounds.size().max_element() * 1e3;
    let c = bounds.center();
    let again = format!(
        "{ONE_FLAKE}\n[[object]]\nshape = \"obj\"\npath = {:?}\nsize_mm = {size_mm}\nposition = [{}, {}, {}]\n",
        obj.display().to_string(),
        c.x,
        c.y,
        c.z
    );
    let a = {
        let desc = config::load(&config).unwrap_or_else(|e| panic!("{e}"));
        Scene::new(&desc).unwrap_or_else(|e| panic!("{e}"))
    };
    let b_dir = dir.join("again");
    std::fs::create_dir_all(&b_dir).unwrap();
    let b = {
        let desc = config::load(&write_config(&b_dir, &again)).unwrap_or_else(|e| panic!("{e}"));
        Scene::new(&desc).unwrap_or_else(|e| panic!("{e}"))
    };

    // Step 2: the same triangles, the same area.
    let pa = &a.prototypes[a.objects[0].prototype as usize];
    let pb = a.prototypes.len(); // b's mesh is its last prototype, after the same snow
    let pb = &b.prototypes[pb];
    let triangles: usize = pa.mesh.polygons.iter().map(|p| p.verts.len() - 2).sum();
    assert_eq!(model.dropped_degenerate, 0);
    assert_eq!(pb.mesh.polygons.len(), triangles);
    let (area_a, area_b) = (pa.mesh.area(), pb.mesh.area());
    assert!(
        (area_a - area_b).abs() <= 1e-4 * area_a,
        "area {area_a} mm^2 against {area_b}"
    );

    // Step 3: the same image.
    let (fa, fb) = (render_one(&a, 0), render_one(&b, 0));
    let mut sky = ONE_FLAKE.to_string();
    sky.push('\n');
    let empty = {
        let desc = config::parse(&sky, Path::new("sky.toml")).unwrap_or_else(|e| panic!("{e}"));
        render_one(&Scene::new(&desc).unwrap(), 0)
    };
    let signal = rmse(&fa, &empty);
    let error = rmse(&fa, &fb);
    eprintln!("flake against sky RMSE {signal}, exported mesh against flake {error}, {triangles} triangles");
    assert!(signal > 0.05, "the flake fills the view: {signal}");
    assert!(
        error < 1e-4,
        "RMSE {error} between the flake and its exported mesh (flake against sky {signal})"
    );
}

#[test]
fn bad_input_exits_with_2_names_the_flag_and_writes_nothing() {
    let dir = temp("bad");
    let config = write_config(&dir, common::SMALL);
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = dir.join("out");
    let cases: Vec<(Vec<String>, PathBuf, &[&str])> = vec![
        (
            vec!["--frame".into(), "6".into()],
            out.clone(),
            &["--frame", "'6'", "goes beyond the shot", "allowed", "K < 6"],
        ),
        (
            vec!["--frame".into(), "1..3".into()],
            out.clone(),
            &["--frame", "'1..3'", "more than one frame", "allowed"],
        ),
        (
            vec!["--frame".into(), "x".into()],
            out.clone(),
            &["--frame", "'x'", "allowed"],
        ),
        (
            vec!["--frame".into(), "0".into()],
            file.clone(),
            &["--out", "a-file", "not a folder", "allowed"],
        ),
        (
            vec!["--frame".into(), "0".into()],
            file.join("sub"),
            &["--out", "not a folder", "allowed"],
        ),
        (
            vec![
                "--frame".into(),
                "0".into(),
                "--format".into(),
                "stl".into(),
            ],
            out.clone(),
            &["--format", "\"stl\"", "allowed", "\"obj\", \"ply\""],
        ),
    ];
    for (args, out_dir, words) in cases {
        let run = bin()
            .arg("export")
            .arg(&config)
            .args(&args)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: one line: {stderr}");
        assert!(stderr.starts_with("error: "), "{stderr}");
        for w in words {
            assert!(stderr.contains(w), "{args:?}: '{w}' missing from: {stderr}");
        }
        assert!(!out.exists(), "{args:?}: the folder was made");
        assert_eq!(std::fs::read(&file).unwrap(), b"x", "the file is untouched");
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["a-file", "scene.toml"], "{args:?}");
    }
}

#[test]
fn exporting_twice_gives_the_same_bytes() {
    let dir = temp("twice");
    let config = write_config(&dir, &small_far_away());
    for format in ["obj", "ply"] {
        let (a, b) = (
            dir.join(format!("{format}-a")),
            dir.join(format!("{format}-b")),
        );
        let quiet = export(
            &config,
            &a,
            &["--frame", "5", "--format", format, "--quiet"],
        );
        assert!(quiet.stderr.is_empty(), "--quiet prints nothing");
        export(&config, &b, &["--frame", "5", "--format", format]);
        let mut names: Vec<_> = std::fs::read_dir(&a)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        let want: &[&str] = if format == "obj" {
            &["flakes.mtl", "flakes.obj", "scene.json"]
        } else {
            &["flakes.ply", "scene.json"]
        };
        assert_eq!(names, want, "no temporary file left");
        for n in names {
            let (x, y) = (
                std::fs::read(a.join(&n)).unwrap(),
                std::fs::read(b.join(&n)).unwrap(),
            );
            assert!(x == y, "{n} differs between two exports");
        }
    }
}
