//! Motion blur and depth of field (docs/method.md §18): where in the shutter and
//! where on the lens each camera sample of a pixel looks from.
//!
//! The shutter is open over `[t - S / 2, t + S / 2]` about frame time `t`, `S =
//! camera.shutter / fps` seconds. A sample's time is kept as its `shift` in `[-0.5,
//! 0.5)`, the fraction of `S` from the frame's time, so that a flake of sweep `m`
//! (its displacement over the open shutter) sits `shift m` from where the frame
//! places it.
//!
//! A pixel's `n` samples are stratified in time (one in each `1 / n` of the
//! shutter, jittered) and on the lens (the golden-ratio sequence in two dimensions
//! with a random shift, mapped to the disc by the concentric map), each paired with
//! the samples in its own random order, all drawn from the stream keyed by (seed, frame, x, y): a pixel's
//! samples depend on nothing else, so frames are the same bytes on any thread count
//! and in any subset of frames.

use glam::Vec2;
use rand::Rng;

use crate::math::{rng, Stream};

/// Where in the shutter and on the lens one camera sample looks from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlurSample {
    /// The sample's time, as a fraction of the open shutter from the frame's time,
    /// in `[-0.5, 0.5)` (0 without a shutter).
    pub shift: f32,
    /// The point on the lens, in the unit disc (the centre without a lens).
    pub lens: Vec2,
}

impl BlurSample {
    /// The frame's time, through the lens centre: the pinhole snapshot.
    pub const STILL: BlurSample = BlurSample {
        shift: 0.0,
        lens: Vec2::ZERO,
    };
}

/// The concentric map of the square `[0, 1)^2` onto the unit disc (Shirley and
/// Chiu 1997): strata stay compact and areas keep their proportions.
pub fn concentric(u: f32, v: f32) -> Vec2 {
    let (a, b) = (2.0 * u - 1.0, 2.0 * v - 1.0);
    if a == 0.0 && b == 0.0 {
        return Vec2::ZERO;
    }
    let quarter = std::f32::consts::FRAC_PI_4;
    let (r, phi) = if a.abs() > b.abs() {
        (a, quarter * (b / a))
    } else {
        (b, 2.0 * quarter - quarter * (a / b))
    };
    Vec2::new(r * phi.cos(), r * phi.sin())
}

/// The `n` samples of pixel `(x, y)` of frame `frame` into `out`: time strata
/// jittered, lens points from the shifted golden-ratio sequence, each in a random
/// order. `time` and `lens` say which of the two vary (the other stays at the
/// frame's time or the lens centre).
pub fn samples(
    seed: u64,
    frame: u32,
    (x, y): (u32, u32),
    n: u32,
    (time, lens): (bool, bool),
    out: &mut Vec<BlurSample>,
) {
    out.clear();
    let n = n.max(1);
    let mut r = rng(seed, Stream::Blur, &[frame as u64, x as u64, y as u64]);
    // Two permutations: the time strata and the lens points are each paired with
    // the samples (and so with the pixel strata of the geometry renderer's samples,
    // taken in index order) at random.
    let mut shuffled = || {
        let mut order: Vec<u32> = (0..n).collect();
        for s in (1..n as usize).rev() {
            let k = r.random_range(0..=s);
            order.swap(s, k);
        }
        order
    };
    let (strata, order) = (shuffled(), shuffled());
    // The plastic number's golden-ratio generalisation to two dimensions.
    const A1: f64 = 0.754_877_666_246_692_8;
    const A2: f64 = 0.569_840_290_998_053_3;
    let (s1, s2): (f64, f64) = (r.random(), r.random());
    for i in 0..n {
        let jitter: f32 = r.random();
        let stratum = strata[i as usize] as f32;
        let shift = if time {
            ((stratum + jitter) / n as f32 - 0.5).clamp(-0.5, 0.5 - f32::EPSILON)
        } else {
            0.0
        };
        let k = order[i as usize] as f64;
        let point = if lens {
            let u = (s1 + k * A1).fract() as f32;
            let v = (s2 + k * A2).fract() as f32;
            concentric(u, v)
        } else {
            Vec2::ZERO
        };
        out.push(BlurSample { shift, lens: point });
    }
}

/// How many samples a pixel takes where its ray meets a flake whose blur is
/// `ratio` times its own size: `ceil(factor (1 + ratio))`, at most `cap`. A point of
/// the blurred flake's image is covered for about `1 / (1 + ratio)` of the samples
/// that stratify the shutter or the lens, so about `factor` samples see it: about
/// the same relative noise on small and large flakes.
pub fn count_for(ratio: f32, factor: f32, cap: u32) -> u32 {
    if ratio.is_nan() || ratio <= 0.0 {
        return 1;
    }
    ((factor * (1.0 + ratio.min(1e6))).ceil() as u32).clamp(1, cap.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_stratified_in_time_repeatable_and_in_the_disc() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for n in [1, 2, 5, 16, 64] {
            samples(7, 3, (4, 9), n, (true, true), &mut a);
            samples(7, 3, (4, 9), n, (true, true), &mut b);
            assert_eq!(a, b);
            assert_eq!(a.len(), n as usize);
            let mut strata: Vec<usize> = a
                .iter()
                .map(|s| ((s.shift + 0.5) * n as f32).floor() as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(
                strata,
                (0..n as usize).collect::<Vec<_>>(),
                "n {n}: one per stratum"
            );
            assert!(a.iter().all(|s| s.lens.length() <= 1.0 + 1e-6));
        }
        samples(7, 4, (4, 9), 16, (true, true), &mut b);
        assert_ne!(a[..16], b[..], "another frame draws other samples");
        samples(7, 3, (4, 9), 8, (false, true), &mut a);
        assert!(a.iter().all(|s| s.shift == 0.0));
        samples(7, 3, (4, 9), 8, (true, false), &mut a);
        assert!(a.iter().all(|s| s.lens == Vec2::ZERO));
    }

    #[test]
    fn the_lens_points_cover_the_disc_evenly() {
        let mut a = Vec::new();
        samples(1, 0, (0, 0), 4096, (false, true), &mut a);
        // Mean at the centre, second moment of the uniform disc (1/2).
        let mean = a.iter().map(|s| s.lens).sum::<Vec2>() / a.len() as f32;
        let second = a.iter().map(|s| s.lens.length_squared()).sum::<f32>() / a.len() as f32;
        assert!(mean.length() < 0.01, "{mean}");
        assert!((second - 0.5).abs() < 0.01, "{second}");
        assert_eq!(count_for(0.0, 3.0, 16), 1);
        assert_eq!(count_for(0.3, 3.0, 16), 4);
        assert_eq!(count_for(3.2, 3.0, 16), 13);
        assert_eq!(count_for(3.2, 6.0, 64), 26);
        assert_eq!(count_for(100.0, 3.0, 16), 16);
        assert_eq!(count_for(f32::NAN, 3.0, 16), 1);
    }
}
