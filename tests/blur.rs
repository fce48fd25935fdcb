//! Issue 15: motion blur and depth of field. One object on a black sky, moving at a
//! known velocity across the view or placed off the plane in focus, drawn by every
//! method and by the geometry renderer: the streak's length (from the image's second
//! moment along the motion: a segment of length M spreads M^2 / 12) equals the
//! projected displacement over the shutter within a pixel, the circle of confusion's
//! diameter (a disc of diameter C spreads C^2 / 8 over both axes) the thin lens's
//! within a pixel, and the light summed over the image stays within 2 % of the still
//! object's. Both where the volume renderer draws the blur in closed form (a widened
//! flake) and where it samples it (a near one); and the two ways agree within 3 %.
//!
//! One ray per pixel samples an object a few pixels wide, so every figure is the
//! mean over sub-pixel placements of the object, each drawn as its own frame (the
//! object placed so that it is there at that frame's time): its time and lens
//! samples then come from their own streams, and the mean averages their noise
//! instead of repeating one draw of it.

use std::path::Path;

use snowfall::{parse_config, render_one, Scene};

const SIZE: u32 = 32;
const FOV_DEG: f32 = 6.7;
const FPS: f32 = 24.0;

/// Pixel edge in metres at depth `z`.
fn pixel_m(z: f32) -> f32 {
    z * 2.0 * (0.5 * FOV_DEG).to_radians().tan() / SIZE as f32
}

/// How the object is drawn.
#[derive(Clone, Copy)]
struct Shot<'a> {
    method: &'a str,
    depth: f32,
    velocity: f32,
    shutter: f32,
    /// (f-number, focus distance); f-number 0 is the pinhole.
    lens: (f32, f32),
    /// Forced level (`None`: by footprint).
    level: Option<u32>,
    extra: &'a str,
}

/// The scene of `shot` with the object at `offset` (metres, across the view) at the
/// time of frame `frame`: each placement is drawn as its own frame, so that its
/// samples come from their own streams (keyed by the frame) while the object stays
/// the same flake.
fn scene(shot: Shot, offset: (f32, f32), frame: u32) -> Scene {
    let (renderer, method) = match shot.method {
        "geometry" => ("geometry", "isotropic"),
        m => ("volume", m),
    };
    let level = shot.level.map_or(String::new(), |l| format!("level = {l}"));
    let text = format!(
        r#"
[output]
width = {SIZE}
height = {SIZE}
frames = 64
fps = {FPS}
[render]
renderer = "{renderer}"
spp = {spp}
max_blur_samples = 1024
blur_sample_factor = 24
{extra}
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = {FOV_DEG}
near = 0.01
far = 200
shutter = {shutter}
aperture_f = {f}
focal_length_mm = 50
focus_distance = {focus}
[sky]
top = [0, 0, 0]
bottom = [0, 0, 0]
[snow]
count = 0
prototypes = 1
size_mm = [4, 4]
mix = {{ plate = 1 }}
[shading]
gamma = 0.3
[texture]
method = "{method}"
resolution = 64
{level}
[[object]]
shape = "flake"
position = [{x}, {y}, {z}]
velocity = [{v}, 0, 0]
rotation_deg = [60, 20, 10]
"#,
        shutter = shot.shutter,
        spp = if shot.depth > 1.0 { 4096 } else { 256 },
        f = shot.lens.0,
        focus = shot.lens.1,
        extra = shot.extra,
        x = offset.0 - shot.velocity * frame as f32 / FPS,
        y = offset.1,
        z = shot.depth,
        v = shot.velocity,
    );
    let desc = parse_config(&text, Path::new("blur.toml")).expect("valid scene");
    Scene::new(&desc).expect("scene")
}

/// What the image shows of the object: its light summed over the pixels and the
/// variance of that light's position along x and along y (pixels^2).
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    light: f64,
    var_x: f64,
    var_y: f64,
}

fn moments_at(shot: Shot, offset: (f32, f32), frame: u32) -> Moments {
    let film = render_one(&scene(shot, offset, frame), frame);
    let (mut sum, mut sx, mut sy, mut sxx, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, p) in film.pixels.iter().enumerate() {
        let l = (p.x + p.y + p.z) as f64 / 3.0;
        let (x, y) = ((k as u32 % SIZE) as f64, (k as u32 / SIZE) as f64);
        sum += l;
        sx += l * x;
        sy += l * y;
        sxx += l * x * x;
        syy += l * y * y;
    }
    let (mx, my) = (sx / sum, sy / sum);
    Moments {
        light: sum,
        var_x: sxx / sum - mx * mx,
        var_y: syy / sum - my * my,
    }
}

/// [`moments_at`] averaged over `p x p` placements `1 / p` of a pixel apart: one
/// ray per pixel samples an object a few pixels wide, and the mean is what it
/// sends, wherever it falls. 3 x 3; 5 x 5 where a sub-pixel flake's blur is sampled
/// (a few samples of a peaked hat per pixel) or traced by the geometry renderer.
fn moments(shot: Shot) -> Moments {
    let p = if shot.extra.contains("blur_analytic = false")
        || (shot.method == "geometry" && shot.depth > 1.0)
    {
        5
    } else {
        3
    };
    let pixel = pixel_m(shot.depth);
    let mut m = Moments::default();
    let share = 1.0 / (p * p) as f64;
    for i in 0..p {
        for j in 0..p {
            let o = (pixel * i as f32 / p as f32, pixel * j as f32 / p as f32);
            let one = moments_at(shot, o, (i * p + j) as u32);
            m.light += one.light * share;
            m.var_x += one.var_x * share;
            m.var_y += one.var_y * share;
        }
    }
    m
}

/// The still shot of `shot`: no shutter, the pinhole.
fn still(shot: Shot) -> Shot {
    Shot {
        shutter: 0.0,
        lens: (0.0, 1.0),
        ..shot
    }
}

const METHODS: [&str; 4] = ["isotropic", "basic", "improved", "geometry"];

/// The two distances of every check: a widened flake (its one-voxel level, drawn in
/// closed form by the volume renderer) and a near one (sampled).
fn cases() -> [(&'static str, f32, Option<u32>); 2] {
    [("widened", 2.5, Some(6)), ("near", 0.25, None)]
}

#[test]
fn a_moving_object_streaks_by_its_displacement_and_keeps_its_light() {
    let mut report = Vec::new();
    let mut failed = false;
    for (case, depth, level) in cases() {
        // About 8 pixels of streak over a 180 degree shutter.
        let velocity = 8.0 * pixel_m(depth) * FPS / 0.5;
        for method in METHODS {
            let shot = Shot {
                method,
                depth,
                velocity,
                shutter: 0.5,
                lens: (0.0, 1.0),
                level,
                extra: "",
            };
            let s = moments(still(shot));
            let b = moments(shot);
            let expected = velocity * 0.5 / FPS / pixel_m(depth);
            let length = (12.0 * (b.var_x - s.var_x)).max(0.0).sqrt();
            let ratio = b.light / s.light;
            let line = format!(
                "{case:>7} {method:>9}: streak {length:.2} px (expected {expected:.2}), light {ratio:.4} of the still object's, across {:.2} -> {:.2}",
                s.var_y, b.var_y
            );
            failed |= (length - expected as f64).abs() > 1.0 || (ratio - 1.0).abs() > 0.02;
            report.push(line);
        }
    }
    let report = report.join("\n");
    eprintln!("{report}");
    assert!(
        !failed,
        "a streak is off by more than 1 px or 2 %:\n{report}"
    );
}

#[test]
fn a_still_object_is_unchanged_by_any_shutter() {
    for method in METHODS {
        for (_, depth, level) in cases() {
            let shot = Shot {
                method,
                depth,
                velocity: 0.0,
                shutter: 0.0,
                lens: (0.0, 1.0),
                level,
                extra: "",
            };
            let still = render_one(&scene(shot, (0.0, 0.0), 0), 0).pixels;
            for shutter in [0.5, 1.0] {
                let open = render_one(&scene(Shot { shutter, ..shot }, (0.0, 0.0), 0), 0).pixels;
                // The geometry renderer's samples draw their own times: the same
                // rays for an object that does not move.
                assert_eq!(open, still, "{method} at {depth} m, shutter {shutter}");
            }
        }
    }
}

/// The thin lens's circle of confusion in pixels for depth `z`, focus `focus`,
/// f-number `f` and a 50 mm lens.
fn coc_px(z: f32, focus: f32, f: f32) -> f32 {
    let aperture = 0.05 / f;
    aperture * (z - focus).abs() / (z * focus) * SIZE as f32
        / (2.0 * (0.5 * FOV_DEG).to_radians().tan())
}

#[test]
fn defocus_follows_the_thin_lens_and_keeps_the_light() {
    let mut report = Vec::new();
    let mut failed = false;
    for (case, depth, level) in cases() {
        // The plane in focus at half the object's depth, the aperture giving a
        // circle of confusion of about 6 pixels there.
        let focus = 0.5 * depth;
        let f = coc_px(depth, focus, 1.0) / 6.0;
        for method in METHODS {
            let shot = Shot {
                method,
                depth,
                velocity: 0.0,
                shutter: 0.0,
                lens: (f, focus),
                level,
                extra: "",
            };
            // In focus: unchanged (the volume renderer: the same bytes).
            let at_focus = Shot {
                depth: focus,
                lens: (f, focus),
                ..shot
            };
            let sharp = render_one(&scene(still(at_focus), (0.0, 0.0), 0), 0).pixels;
            let focused = render_one(&scene(at_focus, (0.0, 0.0), 0), 0).pixels;
            if method == "geometry" {
                let diff: f32 = sharp
                    .iter()
                    .zip(&focused)
                    .map(|(a, b)| (*a - *b).abs().max_element())
                    .fold(0.0, f32::max);
                let peak = sharp.iter().map(|p| p.max_element()).fold(0.0, f32::max);
                assert!(
                    diff <= 0.35 * peak,
                    "{case} geometry in focus: {diff} of {peak}"
                );
            } else {
                assert_eq!(sharp, focused, "{case} {method}: in focus but changed");
            }
            let s = moments(still(shot));
            let b = moments(shot);
            let expected = coc_px(depth, focus, f);
            let spread = (b.var_x + b.var_y) - (s.var_x + s.var_y);
            let diameter = (8.0 * spread).max(0.0).sqrt();
            let ratio = b.light / s.light;
            failed |= (diameter - expected as f64).abs() > 1.0 || (ratio - 1.0).abs() > 0.02;
            report.push(format!(
                "{case:>7} {method:>9}: f/{f:.2} focus {focus} m: disc {diameter:.2} px (expected {expected:.2}), light {ratio:.4} of the sharp object's"
            ));
        }
    }
    let report = report.join("\n");
    eprintln!("{report}");
    assert!(
        !failed,
        "a circle of confusion is off by more than 1 px or 2 %:\n{report}"
    );
}

#[test]
fn the_closed_form_and_the_sampled_blur_agree() {
    let (_, depth, level) = cases()[0];
    let velocity = 8.0 * pixel_m(depth) * FPS / 0.5;
    let focus = 0.5 * depth;
    let f = coc_px(depth, focus, 1.0) / 6.0;
    let mut report = Vec::new();
    let mut failed = false;
    for method in ["isotropic", "basic", "improved"] {
        for (what, shutter, lens) in [
            ("streak", 0.5, (0.0, 1.0)),
            ("disc", 0.0, (f, focus)),
            ("both", 0.5, (f, focus)),
        ] {
            let shot = Shot {
                method,
                depth,
                velocity,
                shutter,
                lens,
                level,
                extra: "",
            };
            let closed = moments(shot);
            let sampled = moments(Shot {
                extra: "blur_analytic = false\nblur_threshold = 0",
                ..shot
            });
            let ratio = closed.light / sampled.light;
            let spread = |m: Moments| (m.var_x + m.var_y).sqrt();
            failed |= (ratio - 1.0).abs() > 0.03;
            report.push(format!(
                "{method:>9} {what:>6}: closed form {ratio:.4} of the sampled light, spread {:.2} vs {:.2} px",
                spread(closed),
                spread(sampled)
            ));
        }
    }
    let report = report.join("\n");
    eprintln!("{report}");
    assert!(
        !failed,
        "the closed form and the samples differ by more than 3 %:\n{report}"
    );
}

#[test]
fn blurred_frames_are_the_same_bytes_on_1_2_and_8_threads() {
    for method in ["improved", "geometry"] {
        let (_, depth, _) = cases()[1];
        let shot = Shot {
            method,
            depth,
            velocity: 8.0 * pixel_m(depth) * FPS / 0.5,
            shutter: 0.5,
            lens: (1.4, 0.6 * depth),
            level: None,
            extra: "",
        };
        let images: Vec<Vec<glam::Vec3>> = [1, 2, 8]
            .iter()
            .map(|&threads| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("pool");
                pool.install(|| render_one(&scene(shot, (0.0, 0.0), 0), 0).pixels)
            })
            .collect();
        assert!(images[0].iter().any(|p| p.max_element() > 0.0));
        assert_eq!(images[0], images[1], "{method}: 1 and 2 threads");
        assert_eq!(images[0], images[2], "{method}: 1 and 8 threads");
    }
}
