//! End-to-end rendering through the library: images a user relies on.

mod common;

use common::{small_with, SMALL};
use glam::Vec3;
use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn mean(film: &Film) -> Vec3 {
    film.pixels.iter().copied().sum::<Vec3>() / film.pixels.len() as f32
}

fn rms_diff(a: &Film, b: &Film) -> f32 {
    let s: f32 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(x, y)| (*x - *y).length_squared())
        .sum();
    (s / a.pixels.len() as f32).sqrt()
}

fn assert_finite(film: &Film) {
    for (i, p) in film.pixels.iter().enumerate() {
        assert!(p.is_finite() && p.min_element() >= 0.0, "pixel {i}: {p:?}");
    }
}

/// Pixels where flakes are drawn: brighter than the sky by a margin.
fn flake_pixels(film: &Film, sky: &Film) -> usize {
    film.pixels
        .iter()
        .zip(&sky.pixels)
        .filter(|(p, s)| (**p - **s).max_element() > 0.02)
        .count()
}

#[test]
fn small_frames_show_flakes_and_every_pixel_is_finite() {
    let desc = common::scene(SMALL);
    let scene = Scene::new(&desc).unwrap();
    let empty = Scene::new(&small_with(&[("snow", "density = 0")])).unwrap();
    let sky = render_one(&empty, 0);
    for k in 0..3 {
        let film = render_one(&scene, k);
        assert_finite(&film);
        let drawn = flake_pixels(&film, &sky);
        assert!(drawn > 50, "frame {k}: only {drawn} flake pixels");
    }
}

#[test]
fn no_flakes_at_all_gives_the_sky() {
    let scene = Scene::new(&small_with(&[("snow", "density = 0")])).unwrap();
    assert_eq!(scene.flake_count(), 0);
    let film = render_one(&scene, 0);
    assert_finite(&film);
    // Top row is the sky's top colour, bottom row its bottom colour.
    let top = film.pixels[32];
    let bottom = film.pixels[47 * 64 + 32];
    assert!((top - scene.desc.sky.top).length() < 0.01, "{top:?}");
    assert!(
        (bottom - scene.desc.sky.bottom).length() < 0.01,
        "{bottom:?}"
    );
}

#[test]
fn frames_move_over_time() {
    let scene = Scene::new(&common::scene(SMALL)).unwrap();
    let a = render_one(&scene, 0);
    let b = render_one(&scene, 1);
    assert!(rms_diff(&a, &b) > 1e-3, "flakes fall between frames");
}

#[test]
fn result_does_not_depend_on_the_marching_step() {
    let coarse = render_one(
        &Scene::new(&small_with(&[("texture", "step = 0.5")])).unwrap(),
        0,
    );
    let fine = render_one(
        &Scene::new(&small_with(&[("texture", "step = 0.125")])).unwrap(),
        0,
    );
    let sky = render_one(
        &Scene::new(&small_with(&[("snow", "density = 0")])).unwrap(),
        0,
    );
    let signal = rms_diff(&fine, &sky);
    let err = rms_diff(&coarse, &fine);
    eprintln!("step 0.5 vs 0.125: rms {err:.5}, signal {signal:.5}");
    assert!(
        err < 0.05 * signal,
        "step 0.5 vs 0.125: rms {err} of signal {signal}"
    );
    let (mc, mf) = (mean(&coarse), mean(&fine));
    assert!((mc - mf).length() < 0.01 * mf.length(), "{mc:?} vs {mf:?}");
}

#[test]
fn extreme_gamma_and_light_stay_finite() {
    for extra in [
        "gamma = 0.0",
        "gamma = 1e-6",
        "gamma = 1e6",
        "gamma = 1e9",
        "c_specular = 100.0\nphong_exponent = 0.0",
    ] {
        let film = render_one(&Scene::new(&small_with(&[("shading", extra)])).unwrap(), 0);
        assert_finite(&film);
    }
    let film = render_one(
        &Scene::new(&small_with(&[("light", "shadows = true\nintensity = 1e6")])).unwrap(),
        0,
    );
    assert_finite(&film);
}

#[test]
fn flakes_shadow_each_other_only_when_asked() {
    let off = render_one(
        &Scene::new(&small_with(&[("snow", "density = 20000")])).unwrap(),
        0,
    );
    let on = render_one(
        &Scene::new(&small_with(&[
            ("snow", "density = 20000"),
            ("light", "shadows = true"),
        ]))
        .unwrap(),
        0,
    );
    assert_finite(&on);
    let (m_off, m_on) = (mean(&off).length(), mean(&on).length());
    eprintln!("mean with shadows {m_on:.4}, without {m_off:.4}");
    assert!(m_on < m_off, "shadows darken: {m_on} vs {m_off}");
    assert!(m_on > 0.5 * m_off, "but not to black: {m_on} vs {m_off}");
}

#[test]
fn coarser_levels_keep_the_brightness() {
    // The same frame with every flake forced one and two levels coarser: the image
    // blurs, but the light the flakes add over the sky stays. In the optically thin
    // limit (small gamma) every level carries the same mass, so the change is small;
    // at the default gamma, what remains is the nonlinearity of exp() on averaged
    // density (coarser flakes absorb less of their own light).
    for (gamma, tolerance) in [(0.02, 0.03), (2.0, 0.25)] {
        let g = format!("gamma = {gamma}");
        let sky = mean(&render_one(
            &Scene::new(&small_with(&[("snow", "density = 0")])).unwrap(),
            0,
        ));
        let base = mean(&render_one(
            &Scene::new(&small_with(&[("shading", &g)])).unwrap(),
            0,
        )) - sky;
        for bias in ["lod_bias = 1.0", "lod_bias = 2.0"] {
            let desc = small_with(&[("texture", bias), ("shading", &g)]);
            let m = mean(&render_one(&Scene::new(&desc).unwrap(), 0)) - sky;
            let rel = (m - base).length() / base.length();
            eprintln!("gamma {gamma}, {bias}: relative change of the flakes' light {rel:.4}");
            assert!(
                rel < tolerance,
                "gamma {gamma}, {bias}: {m:?} vs {base:?} ({rel})"
            );
        }
    }
}

#[test]
fn a_scene_a_million_metres_from_the_origin_renders_like_one_at_it() {
    let at_origin = render_one(&Scene::new(&common::scene(SMALL)).unwrap(), 2);
    let far = common::small_with(&[(
        "camera",
        "position = [1e6, 0.0, -1e6]\ntarget = [1e6, 0.0, -999999.0]",
    )]);
    let moved = render_one(&Scene::new(&far).unwrap(), 2);
    assert_finite(&moved);
    let err = rms_diff(&at_origin, &moved);
    eprintln!("1e6 m away vs at the origin: rms {err}");
    assert!(err < 1e-3, "rms {err}");
}

#[test]
fn a_one_pixel_image_of_many_flakes_renders() {
    // Every flake of the default scene crosses this one pixel's ray, widened to the
    // pixel: they are composited one by one, so this finishes in well under a second
    // (it once took minutes).
    let desc = common::scene("[output]\nwidth = 1\nheight = 1\nframes = 1\n");
    let scene = Scene::new(&desc).unwrap();
    assert!(scene.flake_count() > 100_000);
    let film = render_one(&scene, 0);
    assert_finite(&film);
}
