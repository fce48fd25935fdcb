//! Issue 16, class 8: the isotropic voxelizer on big meshes. 10,000 copies of one
//! triangle (in every vertex order) and a 40,000-triangle sphere voxelize at 64^3
//! quickly, through the binary, and the copies draw what one triangle draws.

mod common;

use std::fmt::Write as _;
use std::time::{Duration, Instant};

const SCENE: &str = "[output]\nwidth = 32\nheight = 32\nframes = 1\n[camera]\nposition = [0, 0, 0]\ntarget = [0, 0, 1]\nfov_deg = 12\nnear = 0.01\n[snow]\ncount = 0\nprototypes = 1\n[texture]\nresolution = 64\nmethod = \"isotropic\"\n[[object]]\nshape = \"obj\"\npath = \"mesh.obj\"\nposition = [0, 0, 0.1]\n";

fn render(dir: &std::path::Path, mesh: &str, out: &str) -> (Duration, Vec<u8>) {
    std::fs::write(dir.join("mesh.obj"), mesh).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.join(out);
    let start = Instant::now();
    let run = common::snowfall(&[
        "render",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--format",
        "png16",
    ]);
    let took = start.elapsed();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success() && !err.contains("panicked"), "{err}");
    (took, std::fs::read(out.join("frame_0000.png")).unwrap())
}

#[test]
fn ten_thousand_coincident_triangles_are_one_triangle() {
    let dir = common::temp_dir("snowfall-bigmesh", "copies");
    let v = "v 0 0 0\nv 1 0.1 0.2\nv 0.3 1 0.5\n";
    let mut copies = v.to_string();
    for i in 0..10_000 {
        copies += ["f 1 2 3\n", "f 2 3 1\n", "f 3 1 2\n", "f 3 2 1\n"][i % 4];
    }
    let (took, many) = render(&dir, &copies, "many");
    // Well under a second on an idle machine (0.02 s); generous for a loaded one.
    assert!(took < Duration::from_secs(20), "{took:?}");
    let (_, one) = render(&dir, &format!("{v}f 1 2 3\n"), "one");
    // The same shadows (the density), and the same mean normal and colour: the
    // frame of one triangle, up to the rounding of sums 10,000 times larger.
    let decode = |b: &[u8]| image::load_from_memory(b).unwrap().to_rgb16().into_raw();
    let (many, one) = (decode(&many), decode(&one));
    let differ = many
        .iter()
        .zip(&one)
        .filter(|(a, b)| a.abs_diff(**b) > 64)
        .count();
    let lit = one.iter().filter(|&&c| c > 0).count();
    assert!(lit > 0 && differ == 0, "{differ} samples differ");
}

#[test]
fn a_fine_sphere_voxelizes_quickly() {
    let dir = common::temp_dir("snowfall-bigmesh", "sphere");
    let stacks = 100;
    let slices = 200;
    let mut obj = String::new();
    for i in 0..=stacks {
        let t = std::f64::consts::PI * i as f64 / stacks as f64;
        for j in 0..slices {
            let p = std::f64::consts::TAU * j as f64 / slices as f64;
            let _ = writeln!(
                obj,
                "v {} {} {}",
                t.sin() * p.cos(),
                t.cos(),
                t.sin() * p.sin()
            );
        }
    }
    let id = |i: usize, j: usize| i * slices + j % slices + 1;
    for i in 0..stacks {
        for j in 0..slices {
            let _ = writeln!(obj, "f {} {} {}", id(i, j), id(i + 1, j), id(i + 1, j + 1));
            let _ = writeln!(obj, "f {} {} {}", id(i, j), id(i + 1, j + 1), id(i, j + 1));
        }
    }
    let (took, png) = render(&dir, &obj, "sphere");
    assert!(took < Duration::from_secs(30), "{took:?}");
    assert!(!png.is_empty());
}
