//! Writes a UV sphere of about N triangles as a Wavefront OBJ, for timing the
//! voxelizers on big meshes (docs/performance.md, "Big meshes"):
//!
//! ```text
//! cargo run --release --example sphere_obj -- 1000000 sphere.obj
//! ```
//!
//! `stacks x 2 stacks` quads, each two triangles (the poles' quads are triangles
//! with a zero-area half), so `4 stacks^2` triangles in all.

use std::io::Write;

fn main() {
    let mut args = std::env::args().skip(1);
    let triangles: usize = args
        .next()
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let path = args.next().unwrap_or_else(|| "sphere.obj".into());
    let stacks = ((triangles as f64 / 4.0).sqrt().round() as usize).max(2);
    let slices = 2 * stacks;
    let mut out = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
    for i in 0..=stacks {
        let theta = std::f64::consts::PI * i as f64 / stacks as f64;
        for j in 0..slices {
            let phi = std::f64::consts::TAU * j as f64 / slices as f64;
            let (x, y, z) = (
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            writeln!(out, "v {x:.7} {y:.7} {z:.7}").unwrap();
        }
    }
    let v = |i: usize, j: usize| i * slices + (j % slices) + 1;
    let mut count = 0;
    for i in 0..stacks {
        for j in 0..slices {
            let (a, b, c, d) = (v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1));
            writeln!(out, "f {a} {b} {c}\nf {a} {c} {d}").unwrap();
            count += 2;
        }
    }
    out.flush().unwrap();
    eprintln!("{path}: {count} triangles");
}
