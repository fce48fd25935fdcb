//! The projected optical depth of a one-voxel level along a view: the line integral
//! of the level's density (in finest-voxel edges, at gamma 1) along each of a grid of
//! parallel rays through it ([`depths_along`]). A flake drawn at its one-voxel level
//! but smaller than a pixel is widened `k` times with its density scaled by `s`
//! (docs/method.md §10); [`widening_scale`] finds the `s` that makes the widened blob
//! absorb, and so send, the light of the flake at its true size, from the profile
//! along the flake's own view direction (found per flake and frame: a table over
//! directions, read by the nearest one, was measured 2-4 % off for the improved type's
//! sharply direction-dependent density at gamma 10, against 0.6 % for this).

use glam::Vec3;

use super::Texture;

/// Rays per side of the grid of parallel rays (`RAYS^2` in all).
pub(crate) const RAYS: usize = 8;
/// Half the side of that grid, in voxels of the level: the density's support projects
/// within `sqrt(3)` of the centre.
pub(crate) const HALF: f32 = 1.8;
/// Midpoint steps along each ray, across the support's longest chord `2 sqrt(3)`.
pub(crate) const STEPS: usize = 12;

/// A square of `rays x rays` parallel rays along the unit `dir` through a one-voxel
/// level of `n` voxels per edge (halo included), centred on the level's centre and
/// `half` voxels to each side, each crossing the density's support (one voxel around
/// the centre on each axis, longest chord [`BlobRays::chord`]). Ray `(i, j)` starts at
/// `centre + u e1 + v e2 - dir chord / 2`, `u = half (2 (i + 1/2) / rays - 1)` (`v`
/// likewise with `j`), `(e1, e2)` the orthonormal pair of `dir`.
pub struct BlobRays {
    centre: Vec3,
    dir: Vec3,
    e1: Vec3,
    e2: Vec3,
    rays: usize,
    half: f32,
}

impl BlobRays {
    pub fn new(n: f32, dir: Vec3, rays: usize, half: f32) -> BlobRays {
        let (e1, e2) = dir.any_orthonormal_pair();
        BlobRays {
            centre: Vec3::splat(0.5 * n),
            dir,
            e1,
            e2,
            rays,
            half,
        }
    }

    /// The support's longest chord, `2 sqrt(3)` voxels: every ray's length.
    pub fn chord() -> f32 {
        2.0 * 3f32.sqrt()
    }

    /// Where ray `(i, j)` starts.
    pub fn start(&self, i: usize, j: usize) -> Vec3 {
        let offset = |k: usize| self.half * (2.0 * (k as f32 + 0.5) / self.rays as f32 - 1.0);
        self.centre + self.e1 * offset(i) + self.e2 * offset(j)
            - self.dir * (0.5 * BlobRays::chord())
    }
}

/// The optical depths of the one-voxel level `texture` along `RAYS^2` parallel rays
/// in the unit direction `dir` (`weights`: a buffer for [`Texture::facing`]).
pub fn depths_along(
    texture: &Texture,
    fine_per_voxel: f32,
    dir: Vec3,
    weights: &mut Vec<(u32, f32)>,
) -> [f32; RAYS * RAYS] {
    let grid = BlobRays::new(texture.resolution() as f32, dir, RAYS, HALF);
    let dt = BlobRays::chord() / STEPS as f32;
    texture.facing(dir, weights);
    let mut out = [0.0f32; RAYS * RAYS];
    for (r, depth) in out.iter_mut().enumerate() {
        let start = grid.start(r % RAYS, r / RAYS);
        let mut sum = 0.0;
        for s in 0..STEPS {
            let p = start + dir * ((s as f32 + 0.5) * dt);
            if texture.maybe_occupied(p) {
                sum += texture.density(p, dir, weights);
            }
        }
        *depth = sum * dt * fine_per_voxel;
    }
    out
}

/// The density factor `s` for a flake drawn `k > 1` times wider whose one-voxel level
/// has the optical depths `depths` (at gamma 1) along parallel rays through it, seen
/// along the view: the widened blob covers `k^2` times the area, so it must absorb
/// `sum(1 - exp(-gamma s depth)) k^2 = sum(1 - exp(-gamma depth))` (and send the
/// same light, emission being proportional to density). For a thin flake `s` tends to
/// `1 / k^2`; a thick one needs less, since spread thinner the same mass absorbs more.
/// Solved by Newton's method on `s`, kept inside a bracket that holds the root.
pub fn widening_scale(depths: &[f32], gamma: f32, k: f32) -> f32 {
    let k2 = (k as f64) * (k as f64);
    let taus: Vec<f64> = depths
        .iter()
        .map(|&d| gamma as f64 * d as f64)
        .filter(|t| *t > 0.0)
        .collect();
    let thin = 1.0 / k2.max(1.0);
    let mass: f64 = taus.iter().sum();
    if mass <= 1e-12 || k2 <= 1.0 {
        return thin as f32;
    }
    let absorbed = |s: f64| taus.iter().map(|t| -(-s * t).exp_m1()).sum::<f64>();
    let target = absorbed(1.0) / k2;
    // absorbed(s) is increasing and concave in s, from 0 to the ray count.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut s = thin.min(hi);
    for _ in 0..60 {
        let f = absorbed(s) - target;
        if f.abs() <= 1e-12 * target {
            break;
        }
        if f > 0.0 {
            hi = s;
        } else {
            lo = s;
        }
        let slope: f64 = taus.iter().map(|t| t * (-s * t).exp()).sum();
        let step = if slope > 0.0 { s - f / slope } else { f64::NAN };
        s = if step > lo && step < hi {
            step
        } else {
            0.5 * (lo + hi)
        };
    }
    s as f32
}

/// The cells of a level that may hold density (by [`Texture::maybe_occupied`] at
/// their centres), as linear indices `i + n (j + n k)` in increasing order, and their
/// bounding box in grid coordinates (`None` for an empty level): the one scan the
/// per-level tables (calibration, sky visibility) start from.
pub fn occupied_cells(texture: &Texture) -> (Vec<u32>, Option<(Vec3, Vec3)>) {
    let n = texture.resolution();
    let mut cells = Vec::new();
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let c = Vec3::new(i as f32, j as f32, k as f32);
                if texture.maybe_occupied(c + Vec3::splat(0.5)) {
                    cells.push(i + n * (j + n * k));
                    lo = lo.min(c);
                    hi = hi.max(c + Vec3::ONE);
                }
            }
        }
    }
    let bounds = (!cells.is_empty()).then_some((lo, hi));
    (cells, bounds)
}

/// The corner of cell `index` (linear, as [`occupied_cells`] gives it) of a level of
/// `n` voxels per edge.
pub fn cell_corner(index: u32, n: u32) -> Vec3 {
    Vec3::new(
        (index % n) as f32,
        (index / n % n) as f32,
        (index / (n * n)) as f32,
    )
}

/// A deterministic number in `[0, 1)` from two integers (a ray's or a point's jitter).
pub fn hash01(a: u32, b: u32) -> f32 {
    let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_add(0x632B_E59B_D9B4_E019);
    h ^= h >> 31;
    h = h.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    h ^= h >> 32;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// The line integral of `texture`'s density along the unit `dir` (`weights` from
/// [`Texture::facing`]) from grid point `p` to where the ray leaves `bounds` (the
/// occupied box, outside which there is no density), in the level's voxel edges:
/// midpoint steps of at most `step` voxels, those closer than `skip` to `p` left out.
pub fn depth_toward(
    texture: &Texture,
    p: Vec3,
    dir: Vec3,
    weights: &[(u32, f32)],
    (lo, hi): (Vec3, Vec3),
    step: f32,
    skip: f32,
) -> f32 {
    let inv = dir.recip();
    let t1 = (lo - p) * inv;
    let t2 = (hi - p) * inv;
    let len = t1.max(t2).min_element().max(0.0);
    let steps = ((len / step).ceil() as u32).clamp(1, 8192);
    let dt = len / steps as f32;
    let mut sum = 0.0f32;
    for s in 0..steps {
        let x = (s as f32 + 0.5) * dt;
        let q = p + dir * x;
        if x >= skip && texture.maybe_occupied(q) {
            sum += texture.density(q, dir, weights);
        }
    }
    sum * dt
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_widened_blob_absorbs_what_the_flake_did() {
        let depths: Vec<f32> = (0..64).map(|i| 0.05 * (i % 9) as f32).collect();
        for gamma in [0.01f32, 1.0, 10.0, 1000.0] {
            for k in [1.01f32, 2.0, 10.0, 1000.0] {
                let s = widening_scale(&depths, gamma, k) as f64;
                let absorbed = |s: f64| {
                    depths
                        .iter()
                        .map(|&d| 1.0 - (-(gamma as f64) * s * d as f64).exp())
                        .sum::<f64>()
                };
                let want = absorbed(1.0);
                let got = (k as f64).powi(2) * absorbed(s);
                assert!(
                    (got / want - 1.0).abs() < 1e-6,
                    "gamma {gamma} k {k}: {got} {want}"
                );
                assert!(s > 0.0 && s <= 1.0);
                // Spread thinner, the same mass absorbs more: never above 1 / k^2.
                assert!(s <= (1.0 / (k as f64).powi(2)) * (1.0 + 1e-6));
            }
        }
        assert_eq!(widening_scale(&[0.0; 4], 1.0, 4.0), 1.0 / 16.0);
        assert_eq!(widening_scale(&depths, 0.0, 4.0), 1.0 / 16.0);
    }
}
