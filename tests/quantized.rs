//! Quantised texture storage (`[texture] storage = "quantized"`, docs/method.md
//! §17): every method's quantised levels answer lookups within their stated error of
//! the float levels, over many random points and directions; they are made the same
//! way every time; and the scene renders the same picture from them within the
//! bound docs/method.md states.
//!
//! The bound (docs/method.md §17): per lookup, `|q - f| <= A |f| + B P`, with `P`
//! the float level's peak density (times the largest emission per unit density for
//! the shading terms) and `A = 0.03`, `B = 0.01`. The per-voxel errors it comes from
//! (a scale within 1.4 %, each 8-bit value within 1/510 of its voxel's scale, a
//! normal within 0.0165 rad) give at most about `A = 0.016` and `B = 0.006`; the
//! measured worst cases are printed with `--nocapture`.

use std::path::Path;
use std::sync::Arc;

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use snowfall::config::{self, Storage};
use snowfall::scene::Scene;
use snowfall::texture::Texture;

const A: f32 = 0.03;
const B: f32 = 0.01;

fn scene(method: &str, storage: &str) -> Scene {
    let text = format!(
        "[snow]\ncount = 0\nprototypes = 4\n[texture]\nmethod = \"{method}\"\nstorage = \"{storage}\"\nresolution = 32\norientations = [24, 12]\n[[object]]\nshape = \"helix\"\nsize_mm = 8\n"
    );
    let desc = config::parse(&text, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"));
    Scene::new(&desc).unwrap_or_else(|e| panic!("{e}"))
}

fn random_unit(r: &mut Pcg64Mcg) -> Vec3 {
    loop {
        let v = Vec3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        );
        let l = v.length();
        if l > 0.1 && l <= 1.0 {
            return v / l;
        }
    }
}

/// The largest error over its bound (at most 1 when within it) over random lookups
/// of one level: density along the view, density toward the light, emission, and
/// the normal tensor.
fn compare_level(float: &Texture, quant: &Texture, scene: &Scene, seed: u64) -> [f32; 4] {
    let mut r = Pcg64Mcg::seed_from_u64(seed);
    let n = float.resolution() as f32;
    let peak = float.peak_density();
    let shading = &scene.desc.shading;
    let emit = shading.c_iso + shading.c_diffuse + shading.c_specular.max(1.0);
    let (mut wf, mut wq, mut wl) = (Vec::new(), Vec::new(), Vec::new());
    let mut worst = [0.0f32; 4];
    let mut hits = 0;
    for _ in 0..20_000 {
        let g = Vec3::new(
            r.random_range(0.0..n),
            r.random_range(0.0..n),
            r.random_range(0.0..n),
        );
        let eye = random_unit(&mut r);
        let light = random_unit(&mut r);
        float.facing(eye, &mut wf);
        quant.facing(eye, &mut wq);
        assert_eq!(wf, wq, "the same direction weights");
        let f = float.lookup(g, eye, &wf, light, shading);
        let q = quant.lookup(g, eye, &wq, light, shading);
        if float.maybe_occupied(g) {
            assert!(
                quant.maybe_occupied(g),
                "quantised skips an occupied cell at {g}"
            );
        }
        if f.density() > 0.0 {
            hits += 1;
        }
        let excess =
            |f: f32, q: f32, p: f32| (q - f).abs() / (A * f.abs() + B * p).max(f32::MIN_POSITIVE);
        let d = excess(f.density(), q.density(), peak);
        float.facing(-light, &mut wl);
        let d2 = excess(
            float.density(g, -light, &wl),
            quant.density(g, -light, &wl),
            peak,
        );
        let ef = float.shade(&f, light, eye, 1.0, 0.3, shading);
        let eq = quant.shade(&q, light, eye, 1.0, 0.3, shading);
        let e = (0..3)
            .map(|c| excess(ef[c], eq[c], peak * emit))
            .fold(f32::MIN, f32::max);
        // The normal tensor `T e`, against its size and the trilinear area `tr T`.
        let te = |t: [f32; 6]| {
            Vec3::new(
                t[0] * eye.x + t[3] * eye.y + t[4] * eye.z,
                t[3] * eye.x + t[1] * eye.y + t[5] * eye.z,
                t[4] * eye.x + t[5] * eye.y + t[2] * eye.z,
            )
        };
        let (tf, tq) = (float.normal_tensor(g), quant.normal_tensor(g));
        let area = tf[0] + tf[1] + tf[2];
        let (vf, vq) = (te(tf), te(tq));
        let nrm = (vq - vf).length()
            / (A * vf.length() + 2.0 * B * area + 3.0 * B * peak).max(f32::MIN_POSITIVE);
        for (w, x) in worst.iter_mut().zip([d, d2, e, nrm]) {
            *w = w.max(x);
        }
    }
    assert!(hits > 0 || float.occupied_voxels() == 0);
    worst
}

fn check_method(method: &str) {
    let f = scene(method, "float");
    let q = scene(method, "quantized");
    assert_eq!(q.desc.texture.storage, Storage::Quantized);
    let levels = f.desc.texture.resolution.trailing_zeros() + 1;
    let mut worst = [0.0f32; 4];
    let mut smaller = (0usize, 0usize);
    for p in 0..f.prototypes.len() as u32 {
        for level in 0..levels {
            let a = f.cache.get(p, level);
            let b = q.cache.get(p, level);
            assert_eq!(a.storage(), Storage::Float);
            assert_eq!(b.storage(), Storage::Quantized);
            assert_eq!(a.method(), b.method());
            assert_eq!(
                (a.resolution(), a.halo(), a.level()),
                (b.resolution(), b.halo(), b.level())
            );
            assert!(b.peak_density() <= a.peak_density() * (1.0 + A) + 1e-6);
            smaller.0 += a.bytes();
            smaller.1 += b.bytes();
            let w = compare_level(&a, &b, &f, 17 + u64::from(p) * 31 + u64::from(level));
            for (x, y) in worst.iter_mut().zip(w) {
                *x = x.max(y);
            }
            assert!(
                w.iter().all(|&x| x <= 1.0),
                "{method} prototype {p} level {level}: error over its bound (density, density toward the light, emission, normal tensor) {w:?}"
            );
        }
    }
    eprintln!(
        "{method}: worst error over its bound (at most 1) {worst:?}; bytes float {} quantised {}",
        smaller.0, smaller.1
    );
    assert!(smaller.1 * 4 < smaller.0, "{method}: {smaller:?}");
}

#[test]
fn quantised_isotropic_lookups_stay_within_their_bound() {
    check_method("isotropic");
}

#[test]
fn quantised_basic_lookups_stay_within_their_bound() {
    check_method("basic");
}

#[test]
fn quantised_improved_lookups_stay_within_their_bound() {
    check_method("improved");
}

#[test]
fn quantised_levels_are_made_the_same_way_every_time() {
    for method in ["isotropic", "basic", "improved"] {
        let a = scene(method, "quantized");
        let b = scene(method, "quantized");
        for p in 0..a.prototypes.len() as u32 {
            for level in [0, 2] {
                let (x, y) = (a.cache.get(p, level), b.cache.get(p, level));
                assert_eq!(x.bytes(), y.bytes());
                assert_eq!(
                    snowfall::texture::encode::encode(&x),
                    snowfall::texture::encode::encode(&y),
                    "{method} prototype {p} level {level}"
                );
            }
        }
    }
}

#[test]
fn quantised_files_round_trip_and_old_or_unknown_versions_are_told_apart() {
    use snowfall::texture::encode::{decode, encode};
    let mut r = Pcg64Mcg::seed_from_u64(3);
    for method in ["isotropic", "basic", "improved"] {
        let f = scene(method, "float");
        let q = scene(method, "quantized");
        for p in 0..q.prototypes.len() as u32 {
            for level in 0..6 {
                let t: Arc<Texture> = q.cache.get(p, level);
                let bytes = encode(&t);
                assert_eq!(&bytes[..8], b"SNOWTEX2");
                let back = decode(&bytes).unwrap_or_else(|e| panic!("{method} {p} {level}: {e}"));
                assert_eq!(back.storage(), Storage::Quantized);
                assert_eq!(back.method(), t.method());
                assert_eq!(encode(&back), bytes, "{method} {p} {level}");
                assert_eq!(back.bytes(), t.bytes());
                assert_eq!(back.peak_density().to_bits(), t.peak_density().to_bits());
                assert_eq!(back.orientations(), t.orientations());
                let n = t.resolution() as f32;
                let shading = &q.desc.shading;
                let mut w = Vec::new();
                for _ in 0..500 {
                    let g = Vec3::new(
                        r.random_range(0.0..n),
                        r.random_range(0.0..n),
                        r.random_range(0.0..n),
                    );
                    let (eye, light) = (random_unit(&mut r), random_unit(&mut r));
                    t.facing(eye, &mut w);
                    let a = t.lookup(g, eye, &w, light, shading);
                    let b = back.lookup(g, eye, &w, light, shading);
                    assert_eq!(a.density().to_bits(), b.density().to_bits());
                    let (ea, eb) = (
                        t.shade(&a, light, eye, 1.0, 0.2, shading),
                        back.shade(&b, light, eye, 1.0, 0.2, shading),
                    );
                    assert_eq!(
                        ea.to_array().map(f32::to_bits),
                        eb.to_array().map(f32::to_bits)
                    );
                }
                // A truncated file is refused with a message, never a panic.
                for cut in [9, bytes.len() / 2, bytes.len() - 1] {
                    assert!(decode(&bytes[..cut]).is_err());
                }
                // Float (version 1) files still decode as before.
                let old = encode(&f.cache.get(p, level));
                assert_eq!(&old[..8], b"SNOWTEX1");
                assert_eq!(decode(&old).map(|t| t.storage()), Ok(Storage::Float));
            }
        }
    }
    let mut future = encode(&scene("improved", "quantized").cache.get(0, 1));
    future[7] = b'3';
    let e = decode(&future).err().unwrap_or_default();
    assert!(e.contains("version '3'") && e.contains("versions 1"), "{e}");
}
