//! A one-voxel level in closed form (docs/method.md §10, "Widened flakes"). The
//! coarsest level of every method stores one voxel inside a one-voxel halo, so its
//! grid is `3^3` and every lookup interpolates that voxel alone: along a direction
//! `d`, its density at grid point `g` is `v(d) tent(g)`, with `v(d)` the voxel's
//! value seen along `d` and
//!
//! `tent(g) = prod_i max(0, 1 - |g_i - 3/2|)`,
//!
//! the trilinear hat of the voxel centred in the grid. The emission of a lookup is
//! proportional to its density in the same way, so along any line the flake is the
//! hat's line integral times numbers that depend on the direction alone. This module
//! gives that integral exactly ([`line_integral`]), the projected optical depths and
//! the self-shadow of a widened flake from it ([`projected_depths`],
//! [`self_light`]), and a table of the self-shadow over pairs of directions
//! ([`SelfLightTable`]) so that a frame of a million widened flakes does not march
//! any of them to find it.

use glam::Vec3;
use rayon::prelude::*;

use super::octahedral;
use super::profile::BlobRays;
use super::Texture;

/// Stored voxels per edge of a one-voxel level (one voxel and its halo).
pub const N: u32 = 3;
/// The voxel's centre on each axis of the grid.
const C: f32 = 1.5;

/// Whether `texture` is a one-voxel level that this module describes.
pub fn is_blob(texture: &Texture) -> bool {
    texture.resolution() == N && texture.halo() == 1
}

/// The hat at grid point `g`.
#[inline]
pub fn tent(g: Vec3) -> f32 {
    let h = |x: f32| (1.0 - (x - C).abs()).max(0.0);
    h(g.x) * h(g.y) * h(g.z)
}

/// `int tent(o + d t) dt` over `t` in `[t0, t1]`, exactly: the hat is a product of
/// three piecewise-linear factors, so between the points where a factor crosses its
/// support's ends or its peak it is a cubic in `t`, integrated exactly by two-point
/// Gauss-Legendre on each piece.
pub fn line_integral(o: Vec3, d: Vec3, t0: f32, t1: f32) -> f32 {
    line_integral_span(o, d, t0, t1).0
}

/// [`line_integral`], and the part `[lo, hi]` of `[t0, t1]` inside the hat's support
/// (empty, with the integral 0, when the line misses it).
#[inline]
pub fn line_integral_span(o: Vec3, d: Vec3, t0: f32, t1: f32) -> (f32, f32, f32) {
    if d == Vec3::ZERO {
        return (0.0, t0, t0);
    }
    // The support [C - 1, C + 1] on each axis clips [t0, t1] (to a finite span, as
    // `d` has a non-zero axis).
    let (mut lo, mut hi) = (t0, t1);
    for a in 0..3 {
        let (oa, da) = (o[a] - C, d[a]);
        if da == 0.0 {
            if oa.abs() >= 1.0 {
                return (0.0, t0, t0);
            }
            continue;
        }
        let (ta, tb) = ((-1.0 - oa) / da, (1.0 - oa) / da);
        let (ta, tb) = if ta < tb { (ta, tb) } else { (tb, ta) };
        lo = lo.max(ta);
        hi = hi.min(tb);
    }
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return (0.0, t0, t0);
    }
    // The peaks inside (lo, hi): at most three breaks, four pieces.
    let mut breaks = [lo, hi, hi, hi, hi];
    let mut count = 1;
    for a in 0..3 {
        if d[a] != 0.0 {
            let t = (C - o[a]) / d[a];
            if t > lo && t < hi {
                breaks[count] = t;
                count += 1;
            }
        }
    }
    breaks[count] = hi;
    breaks[..=count].sort_unstable_by(f32::total_cmp);
    const G: f32 = 0.288_675_13; // 1 / (2 sqrt 3)
    let mut sum = 0.0;
    for w in breaks[..=count].windows(2) {
        let (a, b) = (w[0], w[1]);
        let (mid, half) = (0.5 * (a + b), b - a);
        if half <= 0.0 {
            continue;
        }
        let at = |t: f32| tent(o + d * t);
        sum += 0.5 * half * (at(mid - G * half) + at(mid + G * half));
    }
    (sum, lo, hi)
}

/// The voxel's value seen along unit `dir`: the density at the grid's centre, where
/// the hat is 1 (`weights`: a buffer for [`Texture::facing`]).
pub fn value_along(texture: &Texture, dir: Vec3, weights: &mut Vec<(u32, f32)>) -> f32 {
    texture.facing(dir, weights);
    texture.density(Vec3::splat(C), dir, weights)
}

/// The optical depths (at gamma 1, in finest-voxel edges) of a one-voxel level whose
/// voxel reads `value` along unit `dir`, along the parallel rays of
/// [`super::profile::depths_along`], by the same midpoint steps but from the hat
/// itself: no texture lookup.
pub fn projected_depths(value: f32, fine_per_voxel: f32, dir: Vec3) -> [f32; 64] {
    let grid = BlobRays::new(N as f32, dir, super::profile::RAYS, super::profile::HALF);
    let steps = super::profile::STEPS;
    let dt = BlobRays::chord() / steps as f32;
    let rays = super::profile::RAYS;
    let mut out = [0.0f32; 64];
    for (r, depth) in out.iter_mut().enumerate().take(rays * rays) {
        let start = grid.start(r % rays, r / rays);
        let mut sum = 0.0;
        for s in 0..steps {
            sum += tent(start + dir * ((s as f32 + 0.5) * dt));
        }
        *depth = sum * value * dt * fine_per_voxel;
    }
    out
}

/// Rays per side and steps per ray of the self-shadow estimate.
const LIGHT_RAYS: usize = 5;
const LIGHT_STEPS: u32 = 8;

/// The self-shadow of a widened flake: the light's transmittance through the flake at
/// its true size, averaged over what the flake sends along the unit `view` (from the
/// eye into the grid), each point weighted by its emission and its transmittance
/// toward the eye. `a = gamma s v(view)` and `b = gamma s v(to_light)` are the
/// optical depths per finest-voxel edge of the hat's peak along the two directions
/// (`s` the flake's true-size density factor). 5 x 5 parallel rays, 8 steps each.
pub fn self_light(a: f32, b: f32, fine_per_voxel: f32, view: Vec3, to_light: Vec3) -> f32 {
    if !(a > 0.0 && b > 0.0) {
        return 1.0;
    }
    let grid = BlobRays::new(N as f32, view, LIGHT_RAYS, 1.5);
    let dt = BlobRays::chord() / LIGHT_STEPS as f32;
    let (mut lit, mut all) = (0.0f64, 0.0f64);
    for i in 0..LIGHT_RAYS {
        for j in 0..LIGHT_RAYS {
            let start = grid.start(i, j);
            let mut transmittance = 1.0f32;
            for k in 0..LIGHT_STEPS {
                let p = start + view * ((k as f32 + 0.5) * dt);
                let d = a * tent(p) * dt * fine_per_voxel;
                if d <= 0.0 {
                    continue;
                }
                let sent = transmittance * (1.0 - (-d).exp());
                let depth = b * fine_per_voxel * line_integral(p, to_light, 0.0, f32::INFINITY);
                lit += (sent * (-depth).exp()) as f64;
                all += sent as f64;
                transmittance *= (-d).exp();
            }
        }
    }
    if all > 0.0 {
        (lit / all) as f32
    } else {
        1.0
    }
}

/// Nodes per side of the full-sphere octahedral square of [`SelfLightTable`].
const SIDE: usize = 8;

/// Node `n` of the [`SIDE`] square.
fn node(n: usize) -> Vec3 {
    octahedral::node(n, SIDE)
}

/// Bilinear taps of a direction on the [`SIDE`] square.
fn taps(v: Vec3) -> [(usize, f32); 4] {
    octahedral::taps(SIDE, v)
}

/// [`self_light`] of one prototype's one-voxel level over pairs of view and light
/// directions (`SIDE^2` each, octahedral), read bilinearly in both: a widened flake's
/// self-shadow in 16 taps instead of 200 samples, each marched toward the light.
/// The voxel's values along the nodes come from the texture, and the true-size
/// density factor `s(view)` from `scale` (the level's calibration, 1 without).
#[derive(Debug, Clone, PartialEq)]
pub struct SelfLightTable {
    /// `self_light` at `(view node e, light node l)`, `e + SIDE^2 l`.
    values: Vec<f32>,
}

impl SelfLightTable {
    pub fn build(
        texture: &Texture,
        fine_per_voxel: f32,
        gamma: f32,
        scale: impl Fn(Vec3) -> f32 + Sync,
    ) -> SelfLightTable {
        let m = SIDE * SIDE;
        let mut weights = Vec::new();
        let values_along: Vec<f32> = (0..m)
            .map(|n| value_along(texture, node(n), &mut weights))
            .collect();
        let values = (0..m * m)
            .into_par_iter()
            .map(|i| {
                let (e, l) = (i % m, i / m);
                let (view, to_light) = (node(e), node(l));
                let s = scale(view);
                let a = gamma * s * values_along[e];
                let b = gamma * s * values_along[l];
                self_light(a, b, fine_per_voxel, view, to_light)
            })
            .collect();
        SelfLightTable { values }
    }

    /// The self-shadow seen along unit `view` (eye into the grid) with the light
    /// toward unit `to_light`.
    pub fn get(&self, view: Vec3, to_light: Vec3) -> f32 {
        let m = SIDE * SIDE;
        let mut out = 0.0;
        for (e, we) in taps(view) {
            if we == 0.0 {
                continue;
            }
            for (l, wl) in taps(to_light) {
                out += we * wl * self.values[e + m * l];
            }
        }
        out
    }

    pub fn bytes(&self) -> usize {
        self.values.len() * std::mem::size_of::<f32>()
    }
}

/// Nodes per side of the octahedral square of [`WideningTable`].
const WIDEN_SIDE: usize = 32;
/// The absorption curve's samples: `y_j = 2^(Y_FIRST + j / Y_PER_OCTAVE)`.
const Y_FIRST: f32 = -20.0;
const Y_PER_OCTAVE: f32 = 2.0;
const Y_COUNT: usize = 65;
/// Rays per side of the parallel rays whose exact line integrals make the table.
const WIDEN_RAYS: usize = 32;

/// The widening scale of every one-voxel level, without a march: along a view `d`
/// the hat's depth on a ray across it is `a p(d)`, with `a = gamma v(d) c f` (the
/// voxel's value, the level's calibration and its finest voxels per voxel) and `p`
/// the line integral of [`tent`] alone, the same for every prototype. The table holds
/// the absorption `G_d(y) = sum (1 - exp(-y p))` over `WIDEN_RAYS^2` parallel rays
/// (exact line integrals), for `WIDEN_SIDE^2` octahedral directions and `Y_COUNT`
/// values of `y` half an octave apart (260 KiB, built once per process);
/// [`WideningTable::scale`] solves `k^2 G_d(s a) = G_d(a)` on it, bilinear in the
/// direction and linear in `(log y, log G)`. [`super::profile::widening_scale`] on
/// [`projected_depths`] (8 x 8 rays, 12 midpoint steps each, Newton's method) solves
/// the same equation for one flake, less accurately and about a hundred times slower.
#[derive(Debug)]
pub struct WideningTable {
    /// `G` at `(node n, sample j)`, `j + Y_COUNT n`.
    absorbed: Vec<f32>,
}

/// The process's one [`WideningTable`], built (in 0.05 s, on the calling thread) by
/// the first caller.
pub fn widening_table() -> &'static WideningTable {
    static TABLE: std::sync::OnceLock<WideningTable> = std::sync::OnceLock::new();
    TABLE.get_or_init(WideningTable::build)
}

fn y_at(j: usize) -> f32 {
    (Y_FIRST + j as f32 / Y_PER_OCTAVE).exp2()
}

impl WideningTable {
    fn build() -> WideningTable {
        let side = WIDEN_SIDE;
        let mut absorbed = vec![0.0f32; side * side * Y_COUNT];
        let rays = WIDEN_RAYS;
        // The hat is symmetric under x -> -x and y -> -y, which flip the octahedral
        // square's coordinates: each node with both coordinates positive stands for
        // its four mirrors.
        let half = side / 2;
        for jn in half..side {
            for in_ in half..side {
                let dir = octahedral::node(in_ + side * jn, side);
                let grid = BlobRays::new(N as f32, dir, rays, super::profile::HALF);
                let p: Vec<f32> = (0..rays * rays)
                    .map(|r| {
                        line_integral(grid.start(r % rays, r / rays), dir, 0.0, BlobRays::chord())
                    })
                    .filter(|&p| p > 0.0)
                    .collect();
                let curve: Vec<f32> = (0..Y_COUNT)
                    .map(|j| {
                        let y = y_at(j) as f64;
                        let g: f64 = p.iter().map(|&p| -(-y * p as f64).exp_m1()).sum();
                        g as f32
                    })
                    .collect();
                for (i, j) in [
                    (in_, jn),
                    (side - 1 - in_, jn),
                    (in_, side - 1 - jn),
                    (side - 1 - in_, side - 1 - jn),
                ] {
                    let n = i + side * j;
                    absorbed[Y_COUNT * n..Y_COUNT * (n + 1)].copy_from_slice(&curve);
                }
            }
        }
        WideningTable { absorbed }
    }

    /// The density factor `s` of a flake widened `k` times, seen along unit `view`
    /// (grid space), whose hat has depth scale `a = gamma v c f`: `1 / k^2` for a thin
    /// flake, less for a thick one, `1` when `k <= 1`.
    pub fn scale(&self, view: Vec3, a: f32, k: f32) -> f32 {
        let k2 = k * k;
        let thin = 1.0 / k2.max(1.0);
        if k2 <= 1.0 || a.is_nan() || a <= 0.0 || !a.is_finite() {
            return thin;
        }
        let taps = octahedral::taps(WIDEN_SIDE, view);
        let g = |j: usize| -> f32 {
            taps.iter()
                .map(|&(n, w)| w * self.absorbed[j + Y_COUNT * n])
                .sum()
        };
        let last = Y_COUNT - 1;
        let Some(at_a) = self.absorbed_at(&g, a) else {
            return thin;
        };
        let target = at_a / k2;
        let g0 = g(0);
        if g0.is_nan() || g0 <= 0.0 {
            return thin;
        }
        let y = if target <= g0 {
            target / g0 * y_at(0)
        } else {
            // The last sample whose absorption is at most the target.
            let (mut lo, mut hi) = (0usize, last);
            if g(hi) <= target {
                return (y_at(last) / a).min(1.0);
            }
            while hi - lo > 1 {
                let mid = (lo + hi) / 2;
                if g(mid) <= target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let (l0, l1) = (g(lo).ln(), g(hi).ln());
            let t = if l1 > l0 {
                (target.ln() - l0) / (l1 - l0)
            } else {
                0.0
            };
            (Y_FIRST + (lo as f32 + t) / Y_PER_OCTAVE).exp2()
        };
        (y / a).clamp(0.0, 1.0)
    }

    /// The absorption `G_d(a)` read in `(log y, log G)` from the curve `g` of one
    /// direction (`None` where the curve has no absorption to read).
    fn absorbed_at(&self, g: &impl Fn(usize) -> f32, a: f32) -> Option<f32> {
        let last = Y_COUNT - 1;
        let x = (a.log2() - Y_FIRST) * Y_PER_OCTAVE;
        Some(if x <= 0.0 {
            // Below the first sample the curve is linear in y.
            g(0) * (a / y_at(0))
        } else if x >= last as f32 {
            g(last)
        } else {
            let j = x as usize;
            let (g0, g1) = (g(j), g(j + 1));
            if g0 <= 0.0 || g1 <= 0.0 {
                return None;
            }
            (g0.ln() + (x - j as f32) * (g1.ln() - g0.ln())).exp()
        })
    }

    /// The absorbed area of the hat at its true size seen along unit `view` (grid
    /// space), its depth scale `a = gamma v c f` (see [`WideningTable::scale`]), in
    /// square voxels of its level: `G_d(a)` times the area of one of its parallel
    /// rays. What a widened flake's splat absorbs, whatever its widening.
    pub fn absorbed_area(&self, view: Vec3, a: f32) -> f32 {
        if !(a > 0.0 && a.is_finite()) {
            return 0.0;
        }
        let taps = octahedral::taps(WIDEN_SIDE, view);
        let g = |j: usize| -> f32 {
            taps.iter()
                .map(|&(n, w)| w * self.absorbed[j + Y_COUNT * n])
                .sum()
        };
        let cell = 2.0 * super::profile::HALF / WIDEN_RAYS as f32;
        self.absorbed_at(&g, a).unwrap_or(0.0) * cell * cell
    }

    pub fn bytes(&self) -> usize {
        self.absorbed.len() * std::mem::size_of::<f32>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn unit(r: &mut impl Rng) -> Vec3 {
        loop {
            let v = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }

    #[test]
    fn the_line_integral_is_exact() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        for _ in 0..200 {
            let o = Vec3::new(
                r.random_range(-1.0..4.0),
                r.random_range(-1.0..4.0),
                r.random_range(-1.0..4.0),
            );
            let d = unit(&mut r) * r.random_range(0.1..3.0);
            let (t0, t1) = (r.random_range(-3.0..1.0), r.random_range(1.0..5.0));
            let got = line_integral(o, d, t0, t1);
            // Fine midpoint sum.
            let n = 20000;
            let dt = (t1 - t0) / n as f32;
            let want: f32 = (0..n)
                .map(|k| tent(o + d * (t0 + (k as f32 + 0.5) * dt)) * dt)
                .sum();
            assert!((got - want).abs() < 2e-4, "{o} {d}: {got} vs {want}");
        }
        // Through the centre along an axis: the 1D hat's area, 1.
        let x = line_integral(Vec3::new(-5.0, 1.5, 1.5), Vec3::X, 0.0, 10.0);
        assert!((x - 1.0).abs() < 1e-6, "{x}");
        assert_eq!(
            line_integral(Vec3::new(-5.0, 2.6, 1.5), Vec3::X, 0.0, 10.0),
            0.0
        );
        assert_eq!(line_integral(Vec3::splat(1.5), Vec3::X, 2.0, 1.0), 0.0);
    }

    /// Every method's one-voxel level is the hat times a value per direction, so the
    /// closed forms stand for its lookups.
    #[test]
    fn every_one_voxel_level_is_the_hat() {
        for method in ["isotropic", "basic", "improved"] {
            for storage in ["float", "quantized"] {
                let desc = crate::config::parse(
                    &format!("[snow]\nprototypes = 3\n[texture]\nmethod = \"{method}\"\nresolution = 16\nstorage = \"{storage}\""),
                    std::path::Path::new("t.toml"),
                )
                .unwrap();
                let protos =
                    std::sync::Arc::new(crate::flake::generate_prototypes(&desc.snow, desc.seed));
                let cache = crate::cache::TextureCache::new(protos, &desc.texture, &desc.shading);
                let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(9);
                let mut weights = Vec::new();
                for p in 0..3 {
                    let t = cache.get(p, 4);
                    assert!(is_blob(&t), "{method}: level 4 of 16^3 is one voxel");
                    for _ in 0..50 {
                        let dir = unit(&mut r);
                        let v = value_along(&t, dir, &mut weights);
                        assert!(v > 0.0);
                        let g = Vec3::new(
                            r.random_range(0.0..3.0),
                            r.random_range(0.0..3.0),
                            r.random_range(0.0..3.0),
                        );
                        let want = if t.maybe_occupied(g) {
                            t.density(g, dir, &weights)
                        } else {
                            0.0
                        };
                        let got = v * tent(g);
                        assert!(
                            (got - want).abs() <= 1e-5 * v,
                            "{method} {storage} p{p} {g}: {got} vs {want}"
                        );
                    }
                    // The projected depths equal the marched ones.
                    let dir = unit(&mut r);
                    let v = value_along(&t, dir, &mut weights);
                    let want = super::super::profile::depths_along(&t, 16.0, dir, &mut weights);
                    let got = projected_depths(v, 16.0, dir);
                    for (g, w) in got.iter().zip(want.iter()) {
                        assert!((g - w).abs() <= 1e-4 * w.max(v), "{method}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_self_light_table_reads_its_nodes_and_stays_bounded() {
        let desc = crate::config::parse(
            "[snow]\nprototypes = 1\n[texture]\nmethod = \"improved\"\nresolution = 16",
            std::path::Path::new("t.toml"),
        )
        .unwrap();
        let protos = std::sync::Arc::new(crate::flake::generate_prototypes(&desc.snow, desc.seed));
        let cache = crate::cache::TextureCache::new(protos, &desc.texture, &desc.shading);
        let t = cache.get(0, 4);
        let table = SelfLightTable::build(&t, 16.0, 3.0, |_| 1.0);
        assert_eq!(table, SelfLightTable::build(&t, 16.0, 3.0, |_| 1.0));
        let mut weights = Vec::new();
        for (e, l) in [(0, 0), (9, 40), (63, 17)] {
            let (view, light) = (node(e), node(l));
            let a = 3.0 * value_along(&t, view, &mut weights);
            let b = 3.0 * value_along(&t, light, &mut weights);
            let want = self_light(a, b, 16.0, view, light);
            assert!((table.get(view, light) - want).abs() < 1e-5);
        }
        assert!(table.values.iter().all(|v| (0.0..=1.0).contains(v)));
        let clear = SelfLightTable::build(&t, 16.0, 0.0, |_| 1.0);
        assert!(clear.values.iter().all(|&v| v == 1.0));
    }

    /// The hat's depths on a fine grid of `rays^2` rays, by its exact line integral.
    fn fine_depths(value: f32, fine_per_voxel: f32, dir: Vec3, rays: usize) -> Vec<f32> {
        let grid = BlobRays::new(N as f32, dir, rays, super::super::profile::HALF);
        (0..rays * rays)
            .map(|r| {
                let start = grid.start(r % rays, r / rays);
                value * fine_per_voxel * line_integral(start, dir, 0.0, BlobRays::chord())
            })
            .collect()
    }

    #[test]
    fn the_widening_table_solves_what_the_march_solves() {
        use super::super::profile::widening_scale;
        let start = std::time::Instant::now();
        let table = widening_table();
        eprintln!("built in {:?}", start.elapsed());
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        // Against a converged solve (48 x 48 exact line integrals), the table and the
        // 8 x 8 march, for flakes thin to opaque (a = gamma v f up to 64, a one-voxel
        // level at gamma 10 whose voxel is full) and beyond.
        for (a_max, table_bound, mean_bound) in [(64.0f32, 0.08f32, 0.005f64), (1000.0, 0.08, 0.01)]
        {
            let (mut worst, mut worst_march, mut sum, mut sum_march) = (0.0f32, 0.0f32, 0.0, 0.0);
            let cases = 300;
            for _ in 0..cases {
                let dir = unit(&mut r);
                let a = a_max * r.random_range(1e-4f32..1.0);
                let k = 2f32.powf(r.random_range(0.01f32..7.0));
                let truth = widening_scale(&fine_depths(a, 1.0, dir, 48), 1.0, k);
                let march = widening_scale(&projected_depths(a, 1.0, dir), 1.0, k);
                let got = table.scale(dir, a, k);
                let (e, em) = ((got / truth - 1.0).abs(), (march / truth - 1.0).abs());
                worst = worst.max(e);
                worst_march = worst_march.max(em);
                sum += e as f64;
                sum_march += em as f64;
            }
            let n = cases as f64;
            eprintln!(
                "a up to {a_max}: table worst {worst:.2e} mean {:.2e}; march worst {worst_march:.2e} mean {:.2e}",
                sum / n,
                sum_march / n
            );
            assert!(worst < table_bound, "worst relative error {worst}");
            assert!(sum / n < mean_bound);
        }
        // The thin limit, the unwidened case and bad input.
        let d = Vec3::new(0.3, -0.5, 0.8).normalize();
        assert!((table.scale(d, 1e-9, 4.0) * 16.0 - 1.0).abs() < 1e-4);
        assert_eq!(table.scale(d, 5.0, 1.0), 1.0);
        assert_eq!(table.scale(d, f32::NAN, 4.0), 1.0 / 16.0);
        assert_eq!(table.scale(d, 0.0, 4.0), 1.0 / 16.0);
        let huge = table.scale(d, 1e30, 4.0);
        assert!(huge.is_finite() && (0.0..=1.0 / 16.0).contains(&huge));
    }
}
