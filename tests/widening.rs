//! Issue 11, item 1: a flake keeps its light as it recedes past the distance where its
//! one-voxel level becomes smaller than a pixel and is widened to the pixel footprint.
//! One flake at its one-voxel level, on a black sky, seen from the last distance at
//! which it is not widened (`d0`) out to ten times that: its summed pixel radiance
//! times `d^2` (the light it sends toward the camera, whatever its size on screen) stays
//! within 2 % of its value at `d0`, for every method and at gamma 0.02, 0.3, 3 and 10.

use std::path::Path;

use snowfall::{parse_config, render_one, Scene};

fn scene(method: &str, gamma: f32, distance: f32, offset: (f32, f32)) -> Scene {
    let text = format!(
        r#"
[output]
width = 96
height = 96
frames = 1
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 20
near = 0.01
far = 200
[sky]
top = [0, 0, 0]
bottom = [0, 0, 0]
[snow]
count = 0
prototypes = 1
mix = {{ aggregate = 1 }}
[shading]
gamma = {gamma}
[texture]
method = "{method}"
resolution = 64
level = 6
[[object]]
shape = "flake"
position = [{x}, {y}, {distance}]
rotation_deg = [50, 20, 10]
"#,
        x = offset.0,
        y = offset.1,
    );
    let desc = parse_config(&text, Path::new("widening.toml")).expect("valid scene");
    Scene::new(&desc).expect("scene")
}

/// How many times the flake is widened at `distance` (1 when it is not).
fn blow_up(distance: f32) -> f32 {
    let s = scene("isotropic", 1.0, distance, (0.0, 0.0));
    let frame = s.prepare_frame(0);
    frame.instances.first().map_or(0.0, |i| i.blow_up)
}

/// The last distance at which the flake is not widened.
fn unwidened_limit() -> f32 {
    let (mut lo, mut hi) = (0.05f32, 50.0f32);
    assert!(blow_up(lo) <= 1.0 && blow_up(hi) > 1.0);
    for _ in 0..40 {
        let mid = (lo * hi).sqrt();
        if blow_up(mid) > 1.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo
}

/// The flake's light toward the camera: summed pixel radiance times `d^2`, averaged
/// over 4 x 4 positions a quarter of a pixel apart (one ray per pixel samples a flake
/// a pixel or two wide; the average is what it sends, wherever it falls).
fn light(method: &str, gamma: f32, distance: f32) -> f64 {
    // Pixel edge in metres at `distance`: fov 20 degrees over 96 pixels.
    let pixel = distance * 2.0 * (10f32).to_radians().tan() / 96.0;
    let mut total = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            let offset = (pixel * i as f32 / 4.0, pixel * j as f32 / 4.0);
            let film = render_one(&scene(method, gamma, distance, offset), 0);
            let sum: f64 = film
                .pixels
                .iter()
                .map(|p| (p.x + p.y + p.z) as f64 / 3.0)
                .sum();
            total += sum;
        }
    }
    total / 16.0 * (distance as f64).powi(2)
}

#[test]
fn widened_flakes_keep_their_light() {
    let d0 = unwidened_limit();
    let factors = [1.25f32, 1.6, 2.0, 3.0, 5.0, 10.0];
    let mut worst: Vec<String> = Vec::new();
    let mut failed = false;
    for method in ["isotropic", "basic", "improved"] {
        for gamma in [0.02f32, 0.3, 3.0, 10.0] {
            let base = light(method, gamma, d0);
            assert!(base > 0.0, "{method} gamma {gamma}: no light at {d0} m");
            let mut row = format!("{method:>9} gamma {gamma:>5}:");
            for f in factors {
                let r = light(method, gamma, d0 * f) / base;
                row.push_str(&format!(" {f}x {r:.4}"));
                failed |= (r - 1.0).abs() > 0.02;
            }
            worst.push(row);
        }
    }
    let table = worst.join("\n");
    eprintln!("unwidened up to {d0:.3} m; light over its value there:\n{table}");
    assert!(
        !failed,
        "a widened flake's light moved by more than 2 %:\n{table}"
    );
}
