//! Small geometric helpers shared by every module: rays, boxes with a slab test that
//! returns entry and exit, and random streams keyed by (seed, ids) so that no result
//! depends on thread order (docs/architecture.md, "Determinism").

pub mod sphere;
use glam::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// A ray `origin + t * dir`; `dir` need not be unit length unless a caller says so.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray { origin, dir }
    }

    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// An axis-aligned box. An empty box has `min > max` on some axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    pub const EMPTY: Bounds = Bounds {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn new(min: Vec3, max: Vec3) -> Self {
        Bounds { min, max }
    }

    /// The smallest box holding all `points`.
    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Self {
        points.into_iter().fold(Bounds::EMPTY, |b, p| b.grow(p))
    }

    pub fn grow(self, p: Vec3) -> Self {
        Bounds {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    pub fn union(self, o: Bounds) -> Self {
        Bounds {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Slab test: the parameter interval `[t_enter, t_exit]` where the ray is inside
    /// the box, clipped to `[t_min, t_max]`; `None` on a miss or an empty interval.
    ///
    /// Rays parallel to a slab are handled without NaN: a zero direction component
    /// gives ±infinity for that slab, and an origin exactly on a face counts as inside.
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
        let inv = ray.dir.recip();
        let mut t0 = t_min;
        let mut t1 = t_max;
        for a in 0..3 {
            let o = ray.origin[a];
            let d = ray.dir[a];
            if d == 0.0 {
                if o < self.min[a] || o > self.max[a] {
                    return None;
                }
                continue;
            }
            let ta = (self.min[a] - o) * inv[a];
            let tb = (self.max[a] - o) * inv[a];
            let (near, far) = if ta <= tb { (ta, tb) } else { (tb, ta) };
            t0 = t0.max(near);
            t1 = t1.min(far);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

/// Mix 64-bit words into one well-spread seed (splitmix64 finaliser applied in turn).
pub fn mix_seed(words: &[u64]) -> u64 {
    let mut h: u64 = 0x243F_6A88_85A3_08D3;
    for &w in words {
        h ^= w.wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = h.wrapping_add(h << 6).wrapping_add(h >> 2);
        let mut z = h;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h = z ^ (z >> 31);
    }
    h
}

/// Purposes of random streams, so that two uses of one id never share numbers.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub enum Stream {
    Prototype = 1,
    Crystal = 2,
    Fall = 3,
    Gust = 4,
    Pixel = 5,
    Aggregate = 6,
    /// Sample positions in a pixel (geometry renderer), keyed by (frame, x, y).
    Sample = 7,
    /// Sky-visibility rays at a surface hit (geometry renderer, `light.ambient_occlusion`),
    /// keyed by (frame, instance, triangle, hit distance bits).
    Occlusion = 8,
    /// Shutter times and lens points of a pixel's samples (`crate::blur`), keyed by
    /// (frame, x, y).
    Blur = 9,
}

/// A random generator for `(seed, purpose, ids...)`; the same key always gives the
/// same numbers, whichever thread asks and in whichever order.
pub fn rng(seed: u64, purpose: Stream, ids: &[u64]) -> Pcg64Mcg {
    let mut words = Vec::with_capacity(ids.len() + 2);
    words.push(seed);
    words.push(purpose as u64);
    words.extend_from_slice(ids);
    Pcg64Mcg::seed_from_u64(mix_seed(&words))
}

/// An orthonormal basis `(t, b)` completing the unit vector `n` (Duff et al. 2017).
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// `(1 - exp(-x)) / x`, stable at 0: a march step's share of its own emission.
#[inline]
pub fn one_minus_exp_over(x: f32) -> f32 {
    if x < 1e-4 {
        1.0 - 0.5 * x
    } else {
        -(-x).exp_m1() / x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn slab_test_enters_and_exits() {
        let b = Bounds::new(Vec3::ZERO, Vec3::ONE);
        let r = Ray::new(Vec3::new(-1.0, 0.5, 0.5), Vec3::X);
        assert_eq!(b.intersect(&r, 0.0, f32::INFINITY), Some((1.0, 2.0)));
        // Starting inside: the interval starts at t_min.
        let r = Ray::new(Vec3::splat(0.5), Vec3::X);
        assert_eq!(b.intersect(&r, 0.0, f32::INFINITY), Some((0.0, 0.5)));
        // Parallel to a face, outside: miss; on the face: inside.
        let r = Ray::new(Vec3::new(-1.0, 1.5, 0.5), Vec3::X);
        assert_eq!(b.intersect(&r, 0.0, f32::INFINITY), None);
        let r = Ray::new(Vec3::new(-1.0, 1.0, 0.5), Vec3::X);
        assert_eq!(b.intersect(&r, 0.0, f32::INFINITY), Some((1.0, 2.0)));
        // Behind the origin: miss.
        let r = Ray::new(Vec3::new(2.0, 0.5, 0.5), Vec3::X);
        assert_eq!(b.intersect(&r, 0.0, f32::INFINITY), None);
    }

    #[test]
    fn streams_are_keyed_not_ordered() {
        let a: u64 = rng(7, Stream::Fall, &[3]).random();
        let _ = rng(7, Stream::Fall, &[4]).random::<u64>();
        let b: u64 = rng(7, Stream::Fall, &[3]).random();
        let c: u64 = rng(7, Stream::Gust, &[3]).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.3, -0.4, 0.866).normalize(),
        ] {
            let (t, b) = basis(n);
            assert!(t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5 && t.dot(b).abs() < 1e-5);
            assert!((t.length() - 1.0).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5);
        }
    }
}
