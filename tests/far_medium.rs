//! The far medium (`render.far_medium`, docs/method.md §19): the light of the far
//! flakes it replaces, its flicker, what it leaves unsimulated, its determinism, and
//! that the geometry reference ignores it.

mod common;

use common::{edit, scene};
use glam::Vec3;
use snowfall::metrics::{flake_light, flicker, Shot};
use snowfall::{render_frame, Integrator, Scene};

/// Deep snow seen from afar: every flake from 4 m to 12 m, a pixel's footprint
/// holding two flakes per octave of depth from about 5.5 m (`far_medium_flakes = 2`),
/// so the medium starts at 6 m (1.5 `near`) and takes over past 7.5 m.
const DEEP: &str = r#"
[scene]
name = "deep"
seed = 5
[output]
width = 128
height = 72
frames = 400
fps = 24
exposure = 1.6
[camera]
position = [0.0, 1.6, 0.0]
target = [0.2, 1.65, 1.0]
fov_deg = 24
near = 4.0
far = 12.0
[light]
direction = [-0.3, -1.0, 0.5]
intensity = 0.8
ambient = 0.45
shadows = true
[snow]
density = 146
prototypes = 6
size_mm = [3.0, 9.0]
mix = { dendrite = 0.3, plate = 0.1, aggregate = 0.6 }
[fall]
wind = [2.5, 0.0, 0.6]
tumble_deg_per_s = 90
[texture]
resolution = 32
[render]
far_medium_flakes = 2
"#;

fn deep(edits: &[(&str, &str)]) -> snowfall::config::SceneDesc {
    scene(&edit(DEEP, edits))
}

/// Frames `frames` of `desc` by the volume renderer, and the flakes in view.
fn films(desc: &snowfall::config::SceneDesc, frames: &[u32]) -> (Vec<Vec<Vec3>>, Vec<usize>) {
    let scene = Scene::new(desc).unwrap();
    frames
        .iter()
        .map(|&k| {
            let f = scene.prepare_frame(k);
            (
                render_frame(&scene, &f, Integrator::for_scene(desc)).pixels,
                f.flakes_in_view(),
            )
        })
        .unzip()
}

/// The sky alone (no flake) of `desc`.
fn sky(desc: &snowfall::config::SceneDesc) -> Vec<Vec3> {
    let mut empty = desc.clone();
    empty.snow.density = 0.0;
    empty.snow.count = Some(0);
    films(&empty, &[0]).0.remove(0)
}

fn light(desc: &snowfall::config::SceneDesc, images: &[Vec<Vec3>]) -> f64 {
    let sky = sky(desc);
    images
        .iter()
        .map(|p| {
            let shot = Shot {
                pixels: p,
                background: &sky,
                width: desc.output.width as usize,
            };
            flake_light(shot, desc.output.exposure)
        })
        .sum()
}

#[test]
fn the_medium_sends_the_far_flakes_light_within_2_percent_at_every_gamma() {
    // Frames two seconds apart: other flakes, turned otherwise (consecutive frames
    // hold the same few thousand far flakes, whose sum is one random draw).
    let frames = [0, 48, 96, 144, 192, 240];
    for gamma in ["0.02", "0.3", "3.0", "10.0"] {
        let line = format!("gamma = {gamma}");
        let on = deep(&[("shading", &line)]);
        let off = deep(&[("shading", &line), ("render", "far_medium = false")]);
        let medium = Scene::new(&on).unwrap().medium.expect("a medium");
        assert!((5.9..6.1).contains(&medium.start), "{}", medium.start);
        let (with, in_view) = films(&on, &frames);
        let (without, all) = films(&off, &frames);
        let ratio = light(&on, &with) / light(&off, &without);
        println!(
            "gamma {gamma}: light with the medium / without {ratio:.4}; flakes in view {} vs {}",
            in_view[0], all[0]
        );
        assert!((ratio - 1.0).abs() < 0.02, "gamma {gamma}: {ratio}");
        // Past the band no flake is simulated: far fewer are placed.
        assert!(in_view[0] * 3 < all[0], "{in_view:?} vs {all:?}");
    }
}

#[test]
fn the_medium_flickers_less_than_the_flakes_it_replaces() {
    let on = deep(&[]);
    let off = deep(&[("render", "far_medium = false")]);
    let frames = [0, 1, 2, 3];
    let (with, _) = films(&on, &frames);
    let (without, _) = films(&off, &frames);
    let a: Vec<&[Vec3]> = with.iter().map(|f| f.as_slice()).collect();
    let b: Vec<&[Vec3]> = without.iter().map(|f| f.as_slice()).collect();
    let f = flicker(&a, &b, on.output.exposure).unwrap();
    println!(
        "frame-to-frame change: medium {:.5}, flakes {:.5}",
        f.change, f.reference_change
    );
    assert!(f.change < f.reference_change, "{f:?}");
}

#[test]
fn frames_with_the_medium_are_the_same_bytes_on_1_and_2_threads_and_alone() {
    let desc = deep(&[]);
    let render = |threads: usize, frames: &[u32]| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| films(&desc, frames).0)
    };
    let one = render(1, &[2]);
    let two = render(2, &[0, 1, 2]);
    assert_eq!(one[0], two[2]);
    // With motion blur and a lens too (the medium is drawn along each sample's ray):
    // the same bytes, and the light of the still frame.
    let blurred = deep(&[(
        "camera",
        "shutter = 0.5\naperture_f = 2.8\nfocal_length_mm = 50\nfocus_distance = 5",
    )]);
    let render_blurred = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| films(&blurred, &[2]).0)
    };
    let (a, b) = (render_blurred(1), render_blurred(2));
    assert_eq!(a, b);
    assert!(a[0].iter().all(|p| p.is_finite()));
    let ratio = light(&blurred, &a) / light(&desc, &one);
    println!("blurred over still light: {ratio:.4}");
    assert!((ratio - 1.0).abs() < 0.02, "{ratio}");
}

#[test]
fn the_geometry_renderer_draws_every_flake_whatever_the_key() {
    let small = |medium: &str| {
        deep(&[
            ("output", "width = 32\nheight = 18"),
            (
                "render",
                &format!("renderer = \"geometry\"\nspp = 1\n{medium}"),
            ),
            ("snow", "density = 20"),
        ])
    };
    let on = small("far_medium = true");
    let off = small("far_medium = false");
    assert!(Scene::new(&on).unwrap().medium.is_none());
    assert_eq!(films(&on, &[0]).0, films(&off, &[0]).0);
}

#[test]
fn gamma_zero_keeps_the_medium_finite_and_lit() {
    let desc = deep(&[("shading", "gamma = 0.0")]);
    let scene = Scene::new(&desc).unwrap();
    let m = scene.medium.as_ref().expect("a medium");
    assert_eq!(m.sigma, 0.0);
    let (images, _) = films(&desc, &[0]);
    assert!(images[0].iter().all(|p| p.is_finite()));
    assert!(light(&desc, &images) > 0.0);
}

#[test]
fn there_is_no_medium_where_its_rule_starts_it_past_far() {
    // The shipped scenes but the blizzard are shallower than where a pixel holds two
    // flakes per octave of depth: nothing changes there.
    for config in ["quickstart", "heavy-snow", "cinematic"] {
        let path = format!("{}/configs/{config}.toml", env!("CARGO_MANIFEST_DIR"));
        let desc = snowfall::load_config(std::path::Path::new(&path)).unwrap();
        assert!(desc.render.far_medium, "{config}");
        assert!(Scene::new(&desc).unwrap().medium.is_none(), "{config}");
    }
    // A smaller K brings it nearer, a larger one farther: past far, none.
    let start = |k: &str| {
        let desc = deep(&[
            ("camera", "near = 1.0"),
            ("render", &format!("far_medium_flakes = {k}")),
        ]);
        Scene::new(&desc).unwrap().medium.map(|m| (m.start, m.full))
    };
    let (a, b) = (start("1").unwrap(), start("2").unwrap());
    assert!(
        a.0 < b.0 && (b.0 / a.0 - 2f32.cbrt()).abs() < 1e-3,
        "{a:?} {b:?}"
    );
    assert!((a.1 - 1.25 * a.0).abs() < 1e-4);
    assert!(start("100").is_none());
}
