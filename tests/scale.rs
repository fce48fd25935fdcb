//! Heavy snow at scale (issue 12): splatting the flakes widened to the pixel footprint
//! gives the image that traversing them gives, and early termination loses at most
//! `render.min_transmittance` of the light behind the point where a ray stops.

use std::path::Path;

use snowfall::film::Extras;
use snowfall::render::render_frame_with;
use snowfall::{parse_config, Film, Integrator, Scene};

/// A field of falling flakes out to 12 m at 80 x 60 pixels: most of them are smaller
/// than a pixel, so most are widened (and so splatted, with `render.splat`).
fn field(density: f32, size_mm: [f32; 2], extra: &str) -> Scene {
    let text = format!(
        r#"
[scene]
seed = 5
[output]
width = 80
height = 60
frames = 1
[camera]
position = [0, 0, 0]
target = [0, 0, 1]
fov_deg = 30
near = 0.05
far = 12
[snow]
density = {density}
prototypes = 3
size_mm = [{lo}, {hi}]
[texture]
resolution = 32
{extra}
"#,
        lo = size_mm[0],
        hi = size_mm[1],
    );
    // Keys of `extra` before its first header belong to [texture].
    let desc = parse_config(&text, Path::new("field.toml")).expect("valid scene");
    Scene::new(&desc).expect("scene")
}

fn render(scene: &Scene, coverage: bool) -> (Film, usize, usize) {
    let frame = scene.prepare_frame(0);
    let extras = Extras {
        coverage,
        ..Extras::default()
    };
    let film = render_frame_with(scene, &frame, Integrator::Volume, extras);
    let widened = frame.instances.iter().filter(|i| i.blow_up > 1.0).count();
    (film, frame.splat_ids.len(), widened)
}

fn rms(a: &Film, b: &Film) -> f64 {
    let sum: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (*p - *q).length_squared() as f64 / 3.0)
        .sum();
    (sum / a.pixels.len() as f64).sqrt()
}

/// Splatted and traversed: the same reconstruction (the one-voxel level's hat, the same
/// density scale and the same shading at the centre), integrated in closed form or
/// marched in small steps, within 1e-3 linear RMS. Isotropic and improved, thin and
/// thick flakes, shadows on and off.
#[test]
fn splatted_and_traversed_images_agree() {
    for (method, gamma, shadows) in [
        ("isotropic", 0.3, false),
        ("improved", 0.3, false),
        ("improved", 3.0, false),
        ("isotropic", 2.0, true),
    ] {
        let keys = |splat: bool| {
            format!(
                "method = \"{method}\"\nstep = 0.25\n[shading]\ngamma = {gamma}\n\
                 [light]\nshadows = {shadows}\n[sky]\ntop = [0, 0, 0]\nbottom = [0, 0, 0]\n[render]\nsplat = {splat}\nmin_transmittance = 0"
            )
        };
        let (splatted, splats, widened) = render(&field(300.0, [3.0, 8.0], &keys(true)), false);
        let (traversed, none, _) = render(&field(300.0, [3.0, 8.0], &keys(false)), false);
        assert_eq!(none, 0, "render.splat = false splats nothing");
        assert!(
            splats > 1000 && splats * 10 >= widened * 9,
            "{method}: {splats} of {widened} widened flakes splatted"
        );
        // What the flakes add to the sky, so that the agreement means something.
        let (sky, _, _) = render(&field(0.0, [3.0, 8.0], &keys(false)), false);
        let snow = rms(&traversed, &sky);
        let e = rms(&splatted, &traversed);
        eprintln!(
            "{method} gamma {gamma} shadows {shadows}: {splats} splats, RMS {e:.2e} (the snow itself: {snow:.2e})"
        );
        assert!(snow > 5e-3, "{method}: the field is visible ({snow})");
        assert!(
            e <= 0.02 * snow,
            "{method} gamma {gamma}: RMS {e:.2e} against the snow's {snow:.2e}"
        );
        assert!(
            e <= 1e-3,
            "{method} gamma {gamma}: splatted vs traversed RMS {e:.2e}"
        );
    }
}

/// A ray stopped at transmittance `T < min_transmittance` drops at most `T` times the
/// light behind it. With ambient light only, every flake sends the same light `c` per
/// unit of opacity, so over a black sky each pixel's loss is at most
/// `min_transmittance * c`, and its coverage rises by at most `min_transmittance`.
#[test]
fn early_termination_stays_within_its_bound() {
    let scene = |min_t: f32| {
        field(
            400.0,
            [8.0, 16.0],
            &format!(
                "method = \"isotropic\"\n[shading]\ngamma = 10000\n\
             [light]\nintensity = 0\nambient = 1\n[sky]\ntop = [0, 0, 0]\nbottom = [0, 0, 0]\n\
             [render]\nmin_transmittance = {min_t}"
            ),
        )
    };
    let (exact, _, _) = render(&scene(0.0), true);
    // The light per unit of opacity, from the pixels the flakes nearly cover.
    let c = exact
        .pixels
        .iter()
        .zip(&exact.coverage)
        .filter(|(_, a)| **a > 0.5)
        .map(|(p, a)| p.max_element() / a)
        .fold(0.0f32, f32::max);
    assert!(c > 0.0, "the field covers pixels");
    let opaque = exact.coverage.iter().filter(|a| **a > 0.999).count();
    let mean_cover = exact.coverage.iter().sum::<f32>() / exact.coverage.len() as f32;
    eprintln!("c {c}, {opaque} opaque pixels, mean coverage {mean_cover}");
    assert!(
        opaque * 5 > exact.coverage.len(),
        "the field is dense enough to stop rays ({opaque} opaque pixels)"
    );
    for min_t in [1e-3f32, 1e-2, 0.1] {
        let (stopped, _, _) = render(&scene(min_t), true);
        let mut worst = 0.0f32;
        let mut changed = 0;
        for k in 0..exact.pixels.len() {
            let lost = (exact.pixels[k] - stopped.pixels[k]).abs().max_element();
            let cover = stopped.coverage[k] - exact.coverage[k];
            assert!(
                lost <= min_t * c * 1.001 + 1e-6,
                "min_transmittance {min_t}: pixel {k} lost {lost} > {min_t} x {c}"
            );
            assert!(
                (-1e-6..=min_t + 1e-6).contains(&cover),
                "min_transmittance {min_t}: pixel {k}'s coverage moved by {cover}"
            );
            worst = worst.max(lost / c);
            changed += usize::from(lost > 0.0);
        }
        eprintln!(
            "min_transmittance {min_t}: worst loss {worst:.2e} of c, {changed} pixels changed"
        );
        assert!(
            changed > 0,
            "min_transmittance {min_t} stops some ray early"
        );
    }
}
