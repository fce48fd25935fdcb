//! Item 7 of docs/method.md §8: grazing rays, rays along voxel faces and
//! through edges and corners, a ray starting inside a flake, a flake nearer than one
//! voxel, and flakes so far that the one-voxel level is used, all finite and
//! continuous. Each test places one flake by hand in a scene with no falling snow.

mod common;

use glam::{Quat, Vec3};
use snowfall::accel::FlakeBvh;
use snowfall::film::Film;
use snowfall::integrator::{Integrator, Scratch};
use snowfall::math::Ray;
use snowfall::render::render_frame;
use snowfall::scene::{Frame, Scene};

fn empty_scene() -> Scene {
    Scene::new(&common::small_with(&[(
        "snow",
        "density = 0\nprototypes = 1",
    )]))
    .unwrap()
}

/// A frame holding prototype 0 at camera-relative `rel` with `rotation`, at the level
/// the scene's rule picks for its distance (or `level`).
fn one_flake(scene: &Scene, rel: Vec3, rotation: Quat, level: Option<u32>) -> Frame {
    let frame = scene.cache.frame(0);
    let (picked, k) = scene.pick_level(frame.fine_voxel() * 1e-3, frame.levels(), rel.length());
    let level = level.unwrap_or(picked);
    let k = if level == picked { k } else { 1.0 };
    let inst = scene.instance(0, 0, rel, rotation, level, k);
    scene.assemble(0, vec![inst], FlakeBvh::new())
}

fn assert_finite(film: &Film) {
    for (i, p) in film.pixels.iter().enumerate() {
        assert!(p.is_finite() && p.min_element() >= 0.0, "pixel {i}: {p:?}");
    }
}

/// Light the flake adds over the sky, summed over the image.
fn excess(scene: &Scene, film: &Film) -> f32 {
    let sky = render_frame(scene, &Frame::empty(0), Integrator::Volume);
    film.pixels
        .iter()
        .zip(&sky.pixels)
        .map(|(p, s)| (*p - *s).element_sum())
        .sum()
}

#[test]
fn ray_starting_inside_a_flake_bound_and_flakes_nearer_than_a_voxel() {
    let scene = empty_scene();
    let half = scene.cache.frame(0).half_extent * 1e-3;
    // From well in front of the flake to the camera inside it, down to its centre.
    let mut previous: Option<f32> = None;
    for i in 0..=20 {
        let z = half * (3.0 - 3.0 * i as f32 / 20.0);
        let frame = one_flake(
            &scene,
            Vec3::new(0.0, 0.0, z),
            Quat::from_rotation_x(0.3),
            Some(0),
        );
        let film = render_frame(&scene, &frame, Integrator::Volume);
        assert_finite(&film);
        let e = excess(&scene, &film);
        assert!(e.is_finite());
        if let Some(p) = previous {
            // No jump when the camera enters the bound (the flake fills the view).
            assert!(
                (e - p).abs() <= 0.6 * p.abs().max(e.abs()) + 1.0,
                "z {z}: {p} -> {e}"
            );
        }
        previous = Some(e);
    }
}

#[test]
fn grazing_rays_and_rays_along_voxel_faces_edges_and_corners() {
    let scene = empty_scene();
    let rel = Vec3::new(0.0, 0.0, 0.3);
    let frame = one_flake(&scene, rel, Quat::IDENTITY, Some(0));
    let inst = &frame.instances[0];
    let n = inst.n as f32;
    let mut scratch = Scratch::default();
    let world_from_grid = inst.grid_from_world.inverse();
    let mut radiance_at = |g_origin: Vec3, g_dir: Vec3| {
        let o = world_from_grid.transform_point3(g_origin);
        let d = world_from_grid.transform_vector3(g_dir).normalize();
        Integrator::Volume.radiance(&scene, &frame, &Ray::new(o, d), &mut scratch)
    };
    // Rays exactly on voxel faces, edges and corners (integer grid coordinates), along
    // every axis and the diagonals, and rays exactly on the bound's faces.
    let mut lit = 0;
    for (a, b) in [
        (0.0, 0.0),
        (n, n),
        (n * 0.5, n * 0.5),
        (n * 0.5, 13.0),
        (0.0, n * 0.5),
    ] {
        for (origin, dir) in [
            (Vec3::new(a, b, -1.0), Vec3::Z),
            (Vec3::new(-1.0, a, b), Vec3::X),
            (Vec3::new(a, -1.0, b), Vec3::Y),
            (Vec3::new(a, b, 0.0) - Vec3::ONE, Vec3::new(1.0, 1.0, 1.0)),
        ] {
            let r = radiance_at(origin, dir);
            assert!(
                r.is_finite() && r.min_element() >= 0.0,
                "{origin:?} {dir:?}: {r:?}"
            );
            lit += usize::from(r.max_element() > 0.1);
        }
    }
    assert!(lit > 0, "some of these rays cross the flake");
    // Grazing: a ray parallel to a face, approaching it; brightness changes smoothly.
    let mut prev: Option<f32> = None;
    for i in 0..=40 {
        let x = -0.5 + i as f32 * 0.025;
        let r = radiance_at(Vec3::new(x, n * 0.5, -1.0), Vec3::Z).element_sum();
        assert!(r.is_finite());
        if let Some(p) = prev {
            assert!((r - p).abs() < 0.05, "x {x}: {p} -> {r}");
        }
        prev = Some(r);
    }
}

#[test]
fn far_flakes_keep_their_light_across_level_switches() {
    // Light added by one flake times distance squared is the flake's flux: it must
    // not jump as the flake recedes through the levels and past the point where even
    // the one-voxel level is smaller than a pixel and is widened to it. In the
    // optically thin limit every level carries the same mass, so the flux stays
    // within 10 % of its median everywhere. At gamma 2 a coarser level absorbs less
    // of its own light (exp() of averaged density), so the flux steps up at each level
    // switch (measured: 0.15 at level 0 to 0.48 at the one-voxel level); within one
    // level, and across the widening of the one-voxel level to the pixel, it must
    // still change smoothly.
    for gamma in [0.02f32, 2.0] {
        let scene = Scene::new(&common::small_with(&[
            ("snow", "density = 0\nprototypes = 1"),
            ("shading", &format!("gamma = {gamma}")),
        ]))
        .unwrap();
        let mut fluxes = Vec::new();
        let mut levels = Vec::new();
        for i in 0..27 {
            let d = 0.05 * 1.25f32.powi(i);
            let rel = Vec3::new(0.0011 * d, -0.0007 * d, d);
            let frame = one_flake(&scene, rel, Quat::from_rotation_y(0.7), None);
            levels.push(frame.instances[0].level);
            let film = render_frame(&scene, &frame, Integrator::Volume);
            assert_finite(&film);
            fluxes.push(excess(&scene, &film) * d * d);
        }
        eprintln!("gamma {gamma}: levels {levels:?}\nflux {fluxes:?}");
        assert_eq!(levels.first(), Some(&0));
        assert_eq!(levels.last(), Some(&(scene.cache.frame(0).levels() - 1)));
        assert!(
            levels.windows(2).all(|w| w[0] <= w[1]),
            "never finer farther: {levels:?}"
        );
        let median = {
            let mut f = fluxes.clone();
            f.sort_by(f32::total_cmp);
            f[f.len() / 2]
        };
        for (i, f) in fluxes.iter().enumerate() {
            if gamma < 0.1 {
                let dev = (f / median - 1.0).abs();
                assert!(
                    dev < 0.1,
                    "gamma {gamma}, step {i} (level {}): flux {f} vs median {median}",
                    levels[i]
                );
            }
            if i > 0 && levels[i] == levels[i - 1] {
                let step = (f / fluxes[i - 1] - 1.0).abs();
                assert!(
                    step < 0.1,
                    "gamma {gamma}, step {i} (level {}): {} -> {f}",
                    levels[i],
                    fluxes[i - 1]
                );
            }
        }
    }
}

#[test]
fn a_flake_a_hundred_kilometres_away_is_finite_and_faint() {
    let scene = empty_scene();
    let frame = one_flake(&scene, Vec3::new(0.0, 0.0, 1e5), Quat::IDENTITY, None);
    assert_eq!(frame.instances[0].level, scene.cache.frame(0).levels() - 1);
    let film = render_frame(&scene, &frame, Integrator::Volume);
    assert_finite(&film);
    assert!(excess(&scene, &film).abs() < 1e-3);
}

#[test]
fn a_sub_pixel_flake_ignores_the_level_bias() {
    // Smaller than a pixel even at one voxel: drawn at that voxel, widened, whatever
    // lod_bias asks, so its light does not change with the bias.
    let lights: Vec<f32> = ["-16", "0", "16"]
        .iter()
        .map(|bias| {
            let scene = Scene::new(&common::small_with(&[
                ("snow", "density = 0\nprototypes = 1"),
                ("texture", &format!("lod_bias = {bias}")),
            ]))
            .unwrap();
            let frame = one_flake(&scene, Vec3::new(0.0, 0.0, 8.0), Quat::IDENTITY, None);
            assert_eq!(frame.instances[0].level, scene.cache.frame(0).levels() - 1);
            assert!(frame.instances[0].blow_up > 1.0);
            excess(&scene, &render_frame(&scene, &frame, Integrator::Volume))
        })
        .collect();
    assert!(lights[0] > 0.0);
    assert!(
        lights
            .iter()
            .all(|l| (l - lights[1]).abs() < 1e-6 * lights[1].abs().max(1.0)),
        "{lights:?}"
    );
}
