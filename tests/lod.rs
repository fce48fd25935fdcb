//! Levels of detail chosen by hand and blended: `texture.level` forces every flake's
//! level (an object's own `level` wins; the one-voxel level still widens a sub-pixel
//! flake), and `texture.lod_blend` cross-fades a flake between its two nearest levels
//! so that a level switch does not pop; `lod_blend = 0` changes nothing.

mod common;

use glam::{Quat, Vec3};
use snowfall::accel::FlakeBvh;
use snowfall::film::Film;
use snowfall::integrator::Integrator;
use snowfall::render::{render_frame, render_one};
use snowfall::scene::{Frame, Scene};

/// One flake object in front of a long lens (4 degrees over 48 pixels), no snow. The
/// flake is 5 mm, its finest voxel about 0.2 mm: from 0.3 m to 6 m it crosses the
/// switches of levels 0 to 5, the one-voxel level.
const ONE_FLAKE: &str = r#"
[output]
width = 64
height = 48
frames = 10000
fps = 10
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 4
near = 0.05
far = 10
[snow]
density = 0
prototypes = 1
size_mm = [5.0, 5.0]
[texture]
resolution = 32
# The defaults these tests were written against (before the defaults study).
method = "isotropic"
lod_bias = 0
[shading]
gamma = 2.0
"#;

/// An object on the view axis at `z` m at time 0, tilted, moving away at `speed` m/s,
/// with `extra` keys.
fn object(z: f32, speed: f32, extra: &str) -> String {
    format!(
        "[[object]]\nshape = \"flake\"\nprototype = 0\nposition = [0.0, 0.0, {z}]\nvelocity = [0.0, 0.0, {speed}]\nrotation_deg = [35, 20, 0]\n{extra}\n"
    )
}

fn scene_of(text: &str) -> Scene {
    Scene::new(&common::scene(text)).unwrap_or_else(|e| panic!("{e}"))
}

fn prepare(scene: &Scene, k: u32) -> Frame {
    scene.prepare(k, FlakeBvh::new(), &mut Default::default())
}

/// Light added over the sky, summed over the image.
fn light(film: &Film, sky: &Film) -> f32 {
    film.pixels
        .iter()
        .zip(&sky.pixels)
        .map(|(p, s)| (*p - *s).element_sum())
        .sum()
}

/// [`ONE_FLAKE`] with `edits`, its flake starting at 0.3 m and moving away at `speed`
/// m/s. Per frame of `frames`: the flake's flux (its light over the sky times its
/// distance squared, which takes out the 1/d^2 of its shrinking image) and the
/// level(s) it is drawn at.
fn fluxes(edits: &[(&str, &str)], speed: f32, frames: &[u32]) -> (Vec<f32>, Vec<Vec<u32>>) {
    let base = common::edit(ONE_FLAKE, edits);
    let fps = common::scene(&base).output.fps;
    let sky = render_one(&scene_of(&base), 0);
    let scene = scene_of(&format!("{base}\n{}", object(0.3, speed, "")));
    let mut flux = Vec::new();
    let mut levels = Vec::new();
    for &k in frames {
        let frame = prepare(&scene, k);
        levels.push(frame.instances.iter().map(|i| i.level).collect());
        let d = 0.3 + speed * k as f32 / fps;
        let film = render_frame(&scene, &frame, Integrator::for_scene(&scene.desc));
        flux.push(light(&film, &sky) * d * d);
    }
    (flux, levels)
}

/// Relative change from each entry to the next.
fn steps(flux: &[f32]) -> Vec<f32> {
    flux.windows(2).map(|w| w[1] / w[0] - 1.0).collect()
}

#[test]
fn a_texture_level_draws_every_flake_at_it_and_an_objects_own_level_wins() {
    for blend in ["lod_blend = 0", "lod_blend = 1"] {
        let text = common::edit(common::SMALL, &[("texture", &format!("level = 2\n{blend}"))])
            + "\n[[object]]\nposition = [0.0, 0.0, 0.3]\nlevel = 4\n[[object]]\nposition = [0.01, 0.0, 0.4]\n";
        let scene = scene_of(&text);
        let frame = prepare(&scene, 0);
        let snow = scene.flake_count() as u32;
        assert!(frame.instances.len() > 100, "{}", frame.instances.len());
        for inst in &frame.instances {
            let expected = if inst.flake == snow { 4 } else { 2 };
            assert_eq!(inst.level, expected, "{blend}: flake {}", inst.flake);
            assert_eq!(inst.blow_up, 1.0, "level 2 is not the one-voxel level");
            assert!(
                inst.twin.is_none(),
                "{blend}: forced levels are not blended"
            );
        }
        assert!(frame.instances.iter().any(|i| i.flake == snow + 1));
    }
}

#[test]
fn at_the_forced_one_voxel_level_a_sub_pixel_flake_is_still_widened() {
    // At 9 m the flake is smaller than a pixel even at one voxel: the rule picks that
    // voxel, widened. Forced to the one-voxel level (by texture.level, or by the
    // object's own level) it is widened just the same and adds the same light; forced
    // to a finer level it is drawn as asked, not widened.
    let sky = render_one(&scene_of(ONE_FLAKE), 0);
    let coarsest = scene_of(ONE_FLAKE).cache.frame(0).levels() - 1;
    let drawn = |texture: &str, own: &str| {
        let base = common::edit(ONE_FLAKE, &[("texture", texture)]);
        let scene = scene_of(&format!("{base}\n{}", object(9.0, 0.0, own)));
        let frame = prepare(&scene, 0);
        assert_eq!(frame.instances.len(), 1);
        let inst = &frame.instances[0];
        let film = render_frame(&scene, &frame, Integrator::Volume);
        (inst.level, inst.blow_up, light(&film, &sky))
    };
    let (level, k, auto) = drawn("", "");
    assert_eq!(level, coarsest);
    assert!(k > 1.2, "blow-up {k}");
    assert!(auto > 0.0);
    let forced = format!("level = {coarsest}");
    for (texture, own) in [(forced.as_str(), ""), ("", forced.as_str())] {
        let (l, kf, lit) = drawn(texture, own);
        assert_eq!(
            (l, kf),
            (coarsest, k),
            "texture '{texture}', object '{own}'"
        );
        let rel = (lit / auto - 1.0).abs();
        eprintln!("forced to {coarsest} (texture '{texture}', object '{own}'): light {lit} vs picked {auto}");
        assert!(rel < 1e-4, "light {lit} vs {auto}");
    }
    let finer = format!("level = {}", coarsest - 1);
    let (l, kf, _) = drawn(&finer, "");
    assert_eq!(
        (l, kf),
        (coarsest - 1, 1.0),
        "a finer forced level is not widened"
    );
    // The object's level wins over texture.level.
    let (l, kf, _) = drawn(&finer, &forced);
    assert_eq!((l, kf), (coarsest, k));
}

#[test]
fn blending_levels_removes_the_pop_at_each_switch() {
    // The flake recedes from 0.3 m to 6 m over 40 frames at 10 fps (1.46 m/s) at the
    // default gamma 2, where a coarser level absorbs less of its own light, so each
    // hard switch makes its flux jump (measured: +12, +19, +16, +29 and +4 % at the
    // switches to levels 1 to 5). With lod_blend = 1 the jump is spread over the
    // level's whole width: the largest frame-to-frame step is +8.8 % (at 0.45 to
    // 0.59 m, where one frame spans 0.4 of a level), and the flux never drops by more
    // than 0.2 % (pixel noise; asserted: 1 %).
    let speed = 5.7 / 3.9;
    let frames: Vec<u32> = (0..40).collect();
    let (hard, hard_levels) = fluxes(&[("texture", "lod_blend = 0")], speed, &frames);
    let (soft, soft_levels) = fluxes(&[("texture", "lod_blend = 1")], speed, &frames);
    let (hard_steps, soft_steps) = (steps(&hard), steps(&soft));
    eprintln!("hard: levels {hard_levels:?}\n  steps {hard_steps:.4?}");
    eprintln!("blended: levels {soft_levels:?}\n  steps {soft_steps:.4?}");
    assert!(hard_levels.iter().all(|l| l.len() == 1));
    let switch = |i: usize| hard_levels[i] != hard_levels[i + 1];
    let largest_hard = (0..hard_steps.len())
        .filter(|&i| switch(i))
        .map(|i| hard_steps[i].abs())
        .fold(0.0, f32::max);
    let largest_soft = soft_steps.iter().map(|s| s.abs()).fold(0.0, f32::max);
    eprintln!("largest step: hard switch {largest_hard:.4}, blended {largest_soft:.4}");
    assert!(largest_hard > 0.2, "the hard rule pops: {largest_hard}");
    assert!(
        largest_soft < 0.5 * largest_hard,
        "blended {largest_soft} vs hard {largest_hard}"
    );
    // A smooth trend: the blended flux never drops by more than noise, and where the
    // hard rule pops the blend takes a much smaller step.
    assert!(
        soft_steps.iter().all(|&s| s > -0.01),
        "blended steps {soft_steps:?}"
    );
    for i in (0..hard_steps.len()).filter(|&i| switch(i) && hard_steps[i] > 0.1) {
        assert!(
            soft_steps[i].abs() < 0.6 * hard_steps[i],
            "frame {i}: blended {} vs hard {}",
            soft_steps[i],
            hard_steps[i]
        );
    }
    assert!(
        soft_levels.iter().any(|l| l.len() == 2),
        "some frames blend"
    );
    // Both end where the levels agree: the blend moves the light, it does not add any.
    assert!(
        (soft[39] / hard[39] - 1.0).abs() < 0.05,
        "{} vs {}",
        soft[39],
        hard[39]
    );
}

#[test]
fn the_blend_changes_continuously_as_a_flake_crosses_a_switch() {
    // 1 cm steps from 2.0 m to 3.2 m across the switch from level 3 to 4 (at 2.55 m;
    // the largest pop above), at 1000 fps and 1 m/s. Hard: one jump of about 29 %.
    // With lod_blend = 0.5 the flake is two instances from 2.14 m to 3.03 m and its
    // flux changes by at most 0.6 % per step (measured).
    let frames: Vec<u32> = (170..=290).map(|i| i * 10).collect();
    let edits = |b: &str| {
        [
            ("output", "fps = 1000".to_string()),
            ("texture", b.to_string()),
        ]
    };
    let run = |b: &str| {
        let e = edits(b);
        let e: Vec<(&str, &str)> = e.iter().map(|(s, v)| (*s, v.as_str())).collect();
        fluxes(&e, 1.0, &frames)
    };
    let (hard, _) = run("lod_blend = 0");
    let (soft, soft_levels) = run("lod_blend = 0.5");
    let largest = |s: Vec<f32>| s.iter().map(|x| x.abs()).fold(0.0, f32::max);
    let (jump, smooth) = (largest(steps(&hard)), largest(steps(&soft)));
    eprintln!("largest 1 cm step: hard {jump:.4}, blended {smooth:.4}");
    assert!(jump > 0.2, "hard jump {jump}");
    assert!(smooth < 0.015, "blended step {smooth}");
    let blended: Vec<f32> = frames
        .iter()
        .zip(&soft_levels)
        .filter(|(_, l)| l.len() == 2)
        .map(|(k, _)| 0.3 + *k as f32 / 1000.0)
        .collect();
    eprintln!(
        "two instances from {:?} to {:?} m",
        blended.first(),
        blended.last()
    );
    assert!(soft_levels.first().is_some_and(|l| l == &[3]));
    assert!(soft_levels.last().is_some_and(|l| l == &[4]));
    assert!(blended.len() > 40, "{} blended distances", blended.len());
}

#[test]
fn two_half_weight_twins_of_one_level_render_as_the_flake() {
    // The integrator sees twins as one flake: their densities add, the light reaching
    // either is attenuated through both (the self-shadowing march crosses the twin's
    // grid), and the shadow ray to other flakes skips both. Two twins of the same level
    // at half the density each must therefore give the single flake's image.
    for shadows in ["shadows = false", "shadows = true"] {
        let text = common::edit(ONE_FLAKE, &[("light", shadows), ("shading", "gamma = 4")]);
        let scene = scene_of(&text);
        let rel = Vec3::new(0.0, 0.0, 0.4);
        let rotation = Quat::from_rotation_x(0.6) * Quat::from_rotation_y(0.4);
        let one = scene.instance(0, 0, rel, rotation, 1, 1.0);
        let mut a = one.clone();
        let mut b = one.clone();
        a.density_scale *= 0.5;
        b.density_scale *= 0.5;
        a.twin = Some(1);
        b.twin = Some(0);
        let frame_of = |instances: Vec<snowfall::scene::Instance>| {
            scene.assemble(0, instances, FlakeBvh::new())
        };
        let sky = render_frame(&scene, &frame_of(vec![]), Integrator::Volume);
        let single = render_frame(&scene, &frame_of(vec![one]), Integrator::Volume);
        let twins = render_frame(
            &scene,
            &frame_of(vec![a.clone(), b.clone()]),
            Integrator::Volume,
        );
        let (l1, l2) = (light(&single, &sky), light(&twins, &sky));
        let worst = single
            .pixels
            .iter()
            .zip(&twins.pixels)
            .map(|(p, q)| (*p - *q).abs().max_element())
            .fold(0.0, f32::max);
        eprintln!("{shadows}: single {l1}, twins {l2}, worst pixel {worst}");
        assert!(l1 > 1.0);
        assert!((l2 / l1 - 1.0).abs() < 1e-4, "{l2} vs {l1}");
        assert!(worst < 1e-4, "worst pixel {worst}");
        // Not linked, the two halves would each see only half the self-shadowing and
        // shadow each other: a different image.
        a.twin = None;
        b.twin = None;
        let unlinked = light(
            &render_frame(&scene, &frame_of(vec![a, b]), Integrator::Volume),
            &sky,
        );
        eprintln!("{shadows}: unlinked {unlinked}");
        assert!((unlinked / l1 - 1.0).abs() > 0.01, "{unlinked} vs {l1}");
    }
}

/// The pixels' bits, to compare images exactly.
fn bits(film: &Film) -> Vec<[u32; 3]> {
    film.pixels
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect()
}

#[test]
fn blended_frames_are_the_same_bytes_on_one_and_two_threads() {
    let desc = common::small_with(&[("texture", "lod_blend = 0.7"), ("light", "shadows = true")]);
    let scene = Scene::new(&desc).unwrap();
    let integrator = Integrator::for_scene(&desc);
    for k in [0, 3] {
        let frame = prepare(&scene, k);
        let twins = frame.instances.iter().filter(|i| i.twin.is_some()).count();
        assert!(twins > 50, "frame {k}: {twins} twin instances");
        for (i, inst) in frame.instances.iter().enumerate() {
            if let Some(j) = inst.twin {
                let other = &frame.instances[j as usize];
                assert_eq!(other.twin, Some(i as u32));
                assert_eq!(other.flake, inst.flake);
                assert_eq!(other.level.abs_diff(inst.level), 1);
                let sum = inst.density_scale + other.density_scale;
                assert!(sum <= 1.0 + 1e-6, "weights sum to the fade: {sum}");
            }
        }
        let films: Vec<Film> = [1, 2]
            .iter()
            .map(|&n| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let frame = prepare(&scene, k);
                    render_frame(&scene, &frame, integrator)
                })
            })
            .collect();
        assert!(bits(&films[0]) == bits(&films[1]), "frame {k} differs");
    }
}

#[test]
fn no_blend_draws_one_instance_per_flake_and_the_same_image() {
    // lod_blend = 0 (written or not) gives the same instances and the same bits; the
    // geometry renderer, which reads no level's texture, never blends.
    let plain = Scene::new(&common::scene(common::SMALL)).unwrap();
    let zero = Scene::new(&common::small_with(&[("texture", "lod_blend = 0")])).unwrap();
    for k in 0..2 {
        let (a, b) = (prepare(&plain, k), prepare(&zero, k));
        assert!(b.instances.iter().all(|i| i.twin.is_none()));
        let key = |f: &Frame| -> Vec<(u32, u32, u32)> {
            f.instances
                .iter()
                .map(|i| (i.flake, i.level, i.density_scale.to_bits()))
                .collect()
        };
        assert_eq!(key(&a), key(&b));
        assert_eq!(b.flakes_in_view(), b.instances.len());
        let integrator = Integrator::for_scene(&plain.desc);
        let (fa, fb) = (
            render_frame(&plain, &a, integrator),
            render_frame(&zero, &b, integrator),
        );
        assert!(bits(&fa) == bits(&fb), "frame {k}");
    }
    let geometry = Scene::new(&common::small_with(&[
        ("texture", "lod_blend = 1"),
        ("render", "renderer = \"geometry\""),
    ]))
    .unwrap();
    let frame = prepare(&geometry, 0);
    assert!(frame.instances.iter().all(|i| i.twin.is_none()));
    // Blended, a flake is two instances but counts once in view.
    let blended = prepare(
        &Scene::new(&common::small_with(&[("texture", "lod_blend = 1")])).unwrap(),
        0,
    );
    let mut ids: Vec<u32> = blended.instances.iter().map(|i| i.flake).collect();
    ids.dedup();
    assert_eq!(blended.flakes_in_view(), ids.len());
    assert!(blended.instances.len() > ids.len() + 100);
}
