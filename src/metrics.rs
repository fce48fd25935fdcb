//! Image metrics against a reference, on linear radiance (after the exposure, before
//! the sRGB encoding: what a PNG frame holds, with 1 = white).
//!
//! - `rmse`: root mean square over every pixel and channel; `psnr = 10 log10(1 / mse)`
//!   (peak 1), capped at [`PSNR_CAP`] dB so identical images give a finite number.
//! - `*_flake`: the image's whole squared error (every pixel) per pixel the reference's
//!   flakes touch: those where the reference differs from its own background (the same
//!   frame with no flake, from the same renderer) by more than [`FLAKE_EPS`] in some
//!   channel. Normalising by the reference's flake pixels, not by the pixels either
//!   image touches, keeps an image that smears a flake over many pixels from diluting
//!   its error; it is the whole-image RMSE scaled by `sqrt(pixels / flake pixels)`.
//! - `rmse_flake_box`: the same after averaging both images over 2 x 2, 4 x 4 and
//!   8 x 8 blocks of pixels ([`BOXES`]; partial blocks at the right and bottom edges
//!   average the pixels they have). Each block's mean error counts once per pixel it
//!   covers, so an error that is the same over a block keeps its size while pixel
//!   noise that averages out drops: it separates a renderer's per-pixel noise from its
//!   bias at the scale a viewer sees.
//! - `bias`: mean luminance of the image minus that of the reference, over every pixel.
//! - `light_ratio`: the flakes' light in the image over theirs in the reference, each
//!   summed over the image as luminance minus its background (1 = no bias; the
//!   measure of popping when it jumps between frames).
//! - Flicker ([`flicker`]): frame-to-frame changes `d_k = F_{k+1} - F_k`. `flicker` is
//!   the RMS of `d_image - d_reference` over every pixel and channel of every pair of
//!   consecutive frames (0 when the image changes exactly as the reference does);
//!   `flicker_ratio` is RMS(`d_image`) / RMS(`d_reference`) (1 = as much change as the
//!   reference, above 1 = flickers more).
//! - Level buckets ([`BUCKETS`], [`bucket_of_level`], [`BucketErrors`]): every pixel
//!   is given to at most one bucket (near, mid, far) by the study, once per frame and
//!   the same for every image compared; a bucket's `rmse_flake` is the squared error
//!   of its pixels per reference flake pixel among them, as `rmse_flake` is of the
//!   whole image.
//! - The reference's own error ([`Moments`], [`ReferenceError`]): per pixel and
//!   channel the variance of its sample mean, `s^2 / n`; its RMS over the image per
//!   flake pixel (normalised as `rmse_flake`) is what the reference's noise adds to
//!   every `rmse_flake` measured against it, in quadrature.

use glam::Vec3;

/// Highest PSNR reported, dB (an MSE of 1e-15).
pub const PSNR_CAP: f64 = 150.0;

/// A pixel differing from its background by more than this (linear, after exposure)
/// in some channel is a flake pixel.
pub const FLAKE_EPS: f32 = 1e-6;

/// The block sizes of `ImageMetrics::rmse_flake_box`.
pub const BOXES: [usize; 3] = [2, 4, 8];

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: Vec3) -> f64 {
    0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64
}

/// PSNR of a mean squared error on a peak of 1, capped at [`PSNR_CAP`]; NaN (no
/// value) for an error that is itself NaN or infinite, never the cap.
pub fn psnr(mse: f64) -> f64 {
    if !(mse.is_finite() && mse >= 0.0) {
        return f64::NAN;
    }
    (10.0 * (1.0 / mse.max(1e-15)).log10()).min(PSNR_CAP)
}

/// `light / reference_light`, or 1 where the reference has no light (the ratio is
/// undefined; an image with light where the reference has none shows in the RMSE).
pub fn ratio(light: f64, reference_light: f64) -> f64 {
    if reference_light.abs() > 1e-12 {
        light / reference_light
    } else {
        1.0
    }
}

/// One image against its reference. An error that has no value is NaN (written as
/// an empty field): every error when an image has a pixel that is not finite, and the
/// `*_flake` ones when the reference has no flake pixel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImageMetrics {
    pub rmse: f64,
    pub psnr: f64,
    pub rmse_flake: f64,
    pub psnr_flake: f64,
    /// `rmse_flake` after averaging both images over the blocks of [`BOXES`].
    pub rmse_flake_box: [f64; 3],
    /// Pixels the reference's flakes touch.
    pub flake_pixels: usize,
    pub bias: f64,
    /// Flake light of the image over the reference's ([`ratio`]).
    pub light_ratio: f64,
    /// Flake light of the image (summed luminance above its background).
    pub light: f64,
    /// Flake light of the reference.
    pub reference_light: f64,
    /// `rmse_flake` per level bucket ([`BUCKETS`]; `None` where the bucket has no
    /// reference flake pixel, or when no buckets were given: [`compare`] gives none).
    pub rmse_bucket: [Option<f64>; 3],
}

/// An image with its background: the same frame rendered with no flake.
#[derive(Clone, Copy)]
pub struct Shot<'a> {
    pub pixels: &'a [Vec3],
    pub background: &'a [Vec3],
    /// Pixels per row (the rows follow one another in `pixels`).
    pub width: usize,
}

/// Summed luminance above the background.
pub fn flake_light(shot: Shot, exposure: f32) -> f64 {
    shot.pixels
        .iter()
        .zip(shot.background)
        .map(|(p, b)| luminance((*p - *b) * exposure))
        .sum()
}

/// `image` against `reference`, both scaled by `exposure` first. Panics if the sizes
/// differ (a caller's bug: both come from one camera).
pub fn compare(image: Shot, reference: Shot, exposure: f32) -> ImageMetrics {
    let n = image.pixels.len();
    assert!(
        reference.pixels.len() == n
            && image.background.len() == n
            && reference.background.len() == n,
        "images of different sizes"
    );
    let (mut sq, mut flake_pixels) = (0.0f64, 0usize);
    let mut bias = 0.0f64;
    for i in 0..n {
        let (p, r) = (image.pixels[i] * exposure, reference.pixels[i] * exposure);
        let d = p - r;
        sq += (d * d).to_array().iter().map(|&v| v as f64).sum::<f64>();
        bias += luminance(p) - luminance(r);
        flake_pixels += is_flake_pixel(reference, i, exposure) as usize;
    }
    // No value (NaN) for an empty image or one with a pixel that is not finite.
    let mse = if n > 0 && sq.is_finite() {
        sq / (3 * n) as f64
    } else {
        f64::NAN
    };
    // No flake in the reference: no flake-pixel error (NaN), not the error per pixel.
    let per_flake_pixel = if flake_pixels > 0 {
        (3 * flake_pixels.min(n)) as f64
    } else {
        f64::NAN
    };
    let mse_flake = if mse.is_finite() {
        sq / per_flake_pixel
    } else {
        f64::NAN
    };
    let rmse_flake_box = BOXES.map(|b| {
        let e = block_squared_error(image.pixels, reference.pixels, image.width, b, exposure);
        if mse_flake.is_finite() && e.is_finite() {
            (e / per_flake_pixel).sqrt()
        } else {
            f64::NAN
        }
    });
    let light = flake_light(image, exposure);
    let reference_light = flake_light(reference, exposure);
    let light_ratio = ratio(light, reference_light);
    ImageMetrics {
        rmse: mse.sqrt(),
        psnr: psnr(mse),
        rmse_flake: mse_flake.sqrt(),
        psnr_flake: psnr(mse_flake),
        rmse_flake_box,
        flake_pixels,
        bias: bias / n.max(1) as f64,
        light_ratio,
        light,
        reference_light,
        rmse_bucket: [None; 3],
    }
}

/// The squared error of `image` against `reference` (after `exposure`, summed over
/// the channels) once both are averaged over `b x b` blocks: each block's mean error,
/// squared, counted once per pixel of the block. A `width` of 0 or one that does not
/// divide the pixel count reads the pixels as one row.
pub fn block_squared_error(
    image: &[Vec3],
    reference: &[Vec3],
    width: usize,
    b: usize,
    exposure: f32,
) -> f64 {
    let n = image.len().min(reference.len());
    let width = if width > 0 && n.is_multiple_of(width) {
        width
    } else {
        n.max(1)
    };
    let height = n / width;
    let b = b.max(1);
    let mut sq = 0.0f64;
    for by in (0..height).step_by(b) {
        for bx in (0..width).step_by(b) {
            let mut sum = [0.0f64; 3];
            let mut count = 0usize;
            for y in by..(by + b).min(height) {
                for x in bx..(bx + b).min(width) {
                    let i = y * width + x;
                    let d = (image[i] - reference[i]) * exposure;
                    for (c, s) in sum.iter_mut().enumerate() {
                        *s += d[c] as f64;
                    }
                    count += 1;
                }
            }
            let count = count.max(1) as f64;
            sq += sum.iter().map(|s| (s / count) * (s / count)).sum::<f64>() * count;
        }
    }
    sq
}

/// The level buckets, by name (`rmse_flake_near`, ... in a study's CSV).
pub const BUCKETS: [&str; 3] = ["near", "mid", "far"];

/// A pixel in no bucket (no flake owns it).
pub const NO_BUCKET: u8 = u8::MAX;

/// The bucket of a flake drawn at `level` of a texture with `levels` levels
/// (`widened`: a sub-pixel flake at the one-voxel level, drawn larger): 0 (near)
/// for levels 0 and 1, where a flake spans about `2^(levels - 1)` and half that many
/// pixels and shows its arms; 2 (far) for the two coarsest levels (from level 2 on)
/// and every widened flake, a few pixels or less; 1 (mid) for the levels between.
/// At 64^3 (seven levels): near 0-1, mid 2-4, far 5-6 and widened.
pub fn bucket_of_level(level: u32, levels: u32, widened: bool) -> u8 {
    let far_from = levels.saturating_sub(2).max(2);
    if widened || level >= far_from {
        2
    } else if level <= 1 {
        0
    } else {
        1
    }
}

/// The levels bucket `b` holds with `levels` levels, as text (`"5-6 and widened"`),
/// or `None` if it holds none (and no widened flake).
pub fn bucket_levels(b: usize, levels: u32) -> Option<String> {
    let ls: Vec<u32> = (0..levels)
        .filter(|&l| bucket_of_level(l, levels, false) as usize == b)
        .collect();
    let span = match (ls.first(), ls.last()) {
        (Some(a), Some(z)) if a == z => format!("{a}"),
        (Some(a), Some(z)) => format!("{a}-{z}"),
        _ => String::new(),
    };
    match (b, span.is_empty()) {
        (2, true) => Some("widened".into()),
        (2, false) => Some(format!("{span} and widened")),
        (_, true) => None,
        (_, false) => Some(span),
    }
}

/// Squared errors and reference flake pixels per bucket, summed over frames.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BucketErrors {
    /// Squared error over the bucket's pixels, summed over the channels.
    pub squared: [f64; 3],
    /// Reference flake pixels (as [`compare`] counts them) in the bucket.
    pub flake_pixels: [usize; 3],
}

impl BucketErrors {
    /// Adds one frame: `buckets` holds each pixel's bucket (or [`NO_BUCKET`]).
    pub fn add(&mut self, image: &[Vec3], reference: Shot, buckets: &[u8], exposure: f32) {
        for (i, &b) in buckets.iter().enumerate() {
            if b >= 3 {
                continue;
            }
            let b = b as usize;
            let d = (image[i] - reference.pixels[i]) * exposure;
            self.squared[b] += (d * d).to_array().iter().map(|&v| v as f64).sum::<f64>();
            self.flake_pixels[b] += is_flake_pixel(reference, i, exposure) as usize;
        }
    }

    /// Bucket `b`'s RMSE per reference flake pixel, `None` if it has none.
    pub fn rmse(&self, b: usize) -> Option<f64> {
        (self.flake_pixels[b] > 0)
            .then(|| (self.squared[b] / (3 * self.flake_pixels[b]) as f64).sqrt())
            .filter(|v| v.is_finite())
    }
}

/// Whether pixel `i` of `shot` shows a flake: it differs from its background by more
/// than [`FLAKE_EPS`] in some channel (after `exposure`).
pub fn is_flake_pixel(shot: Shot, i: usize, exposure: f32) -> bool {
    ((shot.pixels[i] - shot.background[i]) * exposure)
        .abs()
        .max_element()
        > FLAKE_EPS
}

/// Running sample moments of one pixel's samples, per channel (Welford's update, in
/// f64).
#[derive(Debug, Clone, Copy, Default)]
pub struct Moments {
    n: u32,
    mean: [f64; 3],
    m2: [f64; 3],
}

impl Moments {
    pub fn push(&mut self, v: Vec3) {
        self.n += 1;
        let n = self.n as f64;
        for c in 0..3 {
            let x = v[c] as f64;
            let d = x - self.mean[c];
            self.mean[c] += d / n;
            self.m2[c] += d * (x - self.mean[c]);
        }
    }

    /// Samples pushed.
    pub fn count(&self) -> u32 {
        self.n
    }

    /// The unbiased sample variance `s^2` per channel (0 below two samples).
    pub fn variance(&self) -> [f64; 3] {
        if self.n < 2 {
            return [0.0; 3];
        }
        self.m2.map(|m| m / (self.n - 1) as f64)
    }

    /// The estimated variance of the samples' mean, `s^2 / n`, per channel: the
    /// standard error squared.
    pub fn variance_of_mean(&self) -> Vec3 {
        let n = self.n.max(1) as f64;
        let v = self.variance().map(|s| (s / n) as f32);
        Vec3::from_array(v)
    }
}

/// The reference's own standard error, summed over frames ([`ReferenceError::add`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceError {
    /// The variance of the mean over every pixel and channel (after exposure).
    pub variance: f64,
    /// Reference flake pixels.
    pub flake_pixels: usize,
    /// Over the flake pixels: the sum and the largest of the per-pixel standard error
    /// (the RMS over the channels of each channel's).
    pub se_sum: f64,
    pub se_max: f64,
    /// The variance of the mean over each bucket's pixels, and its flake pixels.
    pub bucket_variance: [f64; 3],
    pub bucket_flake_pixels: [usize; 3],
}

impl ReferenceError {
    /// Adds one frame of the reference: `variance` per pixel and channel (before
    /// exposure, [`Moments::variance_of_mean`]), `buckets` per pixel.
    pub fn add(&mut self, reference: Shot, variance: &[Vec3], buckets: &[u8], exposure: f32) {
        let e2 = (exposure as f64) * (exposure as f64);
        for (i, v) in variance.iter().enumerate() {
            let v: f64 = v.to_array().iter().map(|&c| c as f64).sum::<f64>() * e2;
            self.variance += v;
            let flake = is_flake_pixel(reference, i, exposure);
            if flake {
                self.flake_pixels += 1;
                let se = (v / 3.0).sqrt();
                self.se_sum += se;
                self.se_max = self.se_max.max(se);
            }
            if let Some(&b) = buckets.get(i).filter(|&&b| b < 3) {
                self.bucket_variance[b as usize] += v;
                self.bucket_flake_pixels[b as usize] += flake as usize;
            }
        }
    }

    /// The RMS standard error per flake pixel, normalised as `rmse_flake` (the
    /// image's whole variance over 3 x the flake pixels): an image equal to the
    /// truth would measure about this `rmse_flake` against the reference.
    /// NaN (no value) when the reference has no flake pixel.
    pub fn rms(&self) -> f64 {
        if self.flake_pixels == 0 {
            return f64::NAN;
        }
        (self.variance / (3 * self.flake_pixels) as f64).sqrt()
    }

    /// The mean per-pixel standard error over the flake pixels (NaN with none).
    pub fn mean(&self) -> f64 {
        if self.flake_pixels == 0 {
            return f64::NAN;
        }
        self.se_sum / self.flake_pixels as f64
    }

    /// [`ReferenceError::rms`] over bucket `b`'s pixels, `None` if it has no flake
    /// pixel.
    pub fn bucket_rms(&self, b: usize) -> Option<f64> {
        (self.bucket_flake_pixels[b] > 0)
            .then(|| (self.bucket_variance[b] / (3 * self.bucket_flake_pixels[b]) as f64).sqrt())
    }
}

/// Temporal change of an animation against its reference's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Flicker {
    /// RMS of `d_image - d_reference`.
    pub flicker: f64,
    /// RMS(`d_image`) / RMS(`d_reference`) (1 when neither changes).
    pub flicker_ratio: f64,
    /// RMS of the image's own frame-to-frame change.
    pub change: f64,
    /// RMS of the reference's own frame-to-frame change.
    pub reference_change: f64,
}

/// Flicker of consecutive frames `images` against `references` (one film per frame,
/// same sizes), after `exposure`. `None` for fewer than two frames.
pub fn flicker(images: &[&[Vec3]], references: &[&[Vec3]], exposure: f32) -> Option<Flicker> {
    if images.len() < 2 || images.len() != references.len() {
        return None;
    }
    let (mut diff, mut own, mut theirs, mut count) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for k in 0..images.len() - 1 {
        let (a0, a1, r0, r1) = (images[k], images[k + 1], references[k], references[k + 1]);
        for i in 0..a0.len() {
            let da = (a1[i] - a0[i]) * exposure;
            let dr = (r1[i] - r0[i]) * exposure;
            for c in 0..3 {
                let (x, y) = (da[c] as f64, dr[c] as f64);
                diff += (x - y) * (x - y);
                own += x * x;
                theirs += y * y;
            }
            count += 3;
        }
    }
    let count = count.max(1) as f64;
    let (change, reference_change) = ((own / count).sqrt(), (theirs / count).sqrt());
    let flicker_ratio = if reference_change > 1e-12 {
        change / reference_change
    } else if change <= 1e-12 {
        1.0
    } else {
        change / 1e-12
    };
    Some(Flicker {
        flicker: (diff / count).sqrt(),
        flicker_ratio,
        change,
        reference_change,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shot<'a>(p: &'a [Vec3], b: &'a [Vec3]) -> Shot<'a> {
        Shot {
            pixels: p,
            background: b,
            width: p.len(),
        }
    }

    #[test]
    fn block_averaged_errors_separate_noise_from_bias() {
        // An 8 x 8 image, every pixel a flake pixel of the reference (0.5 over 0).
        let bg = vec![Vec3::ZERO; 64];
        let reference = vec![Vec3::splat(0.5); 64];
        fn at<'a>(p: &'a [Vec3], bg: &'a [Vec3]) -> Shot<'a> {
            Shot {
                pixels: p,
                background: bg,
                width: 8,
            }
        }
        // A bias of +0.1 everywhere: the same error at every scale.
        let biased: Vec<Vec3> = reference.iter().map(|v| *v + 0.1).collect();
        let m = compare(at(&biased, &bg), at(&reference, &bg), 1.0);
        assert!((m.rmse_flake - 0.1).abs() < 1e-6, "{m:?}");
        for r in m.rmse_flake_box {
            assert!((r - 0.1).abs() < 1e-6, "{m:?}");
        }
        // A checkerboard of +-0.1: 0.1 per pixel, 0 once averaged over 2 x 2 or more.
        let checker: Vec<Vec3> = (0..64)
            .map(|i| reference[i] + Vec3::splat(if (i % 8 + i / 8) % 2 == 0 { 0.1 } else { -0.1 }))
            .collect();
        let m = compare(at(&checker, &bg), at(&reference, &bg), 1.0);
        assert!((m.rmse_flake - 0.1).abs() < 1e-6, "{m:?}");
        assert!(m.rmse_flake_box.iter().all(|r| *r < 1e-6), "{m:?}");
        // Stripes of two columns: averaged out by 4 x 4 and 8 x 8, not by 2 x 2.
        let stripes: Vec<Vec3> = (0..64)
            .map(|i| reference[i] + Vec3::splat(if (i % 8) / 2 % 2 == 0 { 0.1 } else { -0.1 }))
            .collect();
        let m = compare(at(&stripes, &bg), at(&reference, &bg), 1.0);
        assert!((m.rmse_flake_box[0] - 0.1).abs() < 1e-6, "{m:?}");
        assert!(
            m.rmse_flake_box[1] < 1e-6 && m.rmse_flake_box[2] < 1e-6,
            "{m:?}"
        );
        // One pixel off by 0.8 in an 8 x 8 block: 0.8 / 8 per pixel over the whole
        // image at 8 x 8 (its block's mean error 0.8 / 64 over 64 pixels).
        let mut one = reference.clone();
        one[9] += Vec3::splat(0.8);
        let m = compare(at(&one, &bg), at(&reference, &bg), 1.0);
        assert!((m.rmse_flake - 0.1).abs() < 1e-6, "{m:?}");
        assert!((m.rmse_flake_box[2] - 0.8 / 64.0).abs() < 1e-6, "{m:?}");
        assert!(
            (m.rmse_flake_box[0] - 0.8 / 4.0 / 4.0).abs() < 1e-6,
            "{m:?}"
        );
    }

    #[test]
    fn the_standard_error_estimate_is_right_on_known_samples() {
        // By hand: 1, 2, 3, 4 has s^2 = 5/3, so the mean's variance is 5/12.
        let mut m = Moments::default();
        for v in [1.0, 2.0, 3.0, 4.0] {
            m.push(Vec3::new(v, 2.0 * v, 7.0));
        }
        let v = m.variance_of_mean();
        assert!((v.x as f64 - 5.0 / 12.0).abs() < 1e-6, "{v}");
        assert!((v.y as f64 - 4.0 * 5.0 / 12.0).abs() < 1e-6, "{v}");
        assert_eq!(v.z, 0.0);
        let mut one = Moments::default();
        one.push(Vec3::ONE);
        assert_eq!(one.variance_of_mean(), Vec3::ZERO);
        // Uniform on [0, 1): sigma^2 = 1/12. Over 4000 means of 256 samples, the
        // estimated variance of a mean averages 1/(12 * 256), and matches the spread
        // the means really have (within 5 %: the spread of 4000 means is known to
        // about 2.2 %).
        use rand::Rng;
        let mut r = crate::math::rng(1, crate::math::Stream::Sample, &[99]);
        let (trials, n) = (4000, 256);
        let (mut est, mut means) = (0.0f64, Vec::new());
        for _ in 0..trials {
            let mut m = Moments::default();
            for _ in 0..n {
                let x: f32 = r.random();
                m.push(Vec3::splat(x));
            }
            est += m.variance_of_mean().x as f64 / trials as f64;
            means.push(m.mean[0]);
        }
        let truth = 1.0 / 12.0 / n as f64;
        assert!((est / truth - 1.0).abs() < 0.01, "{est} against {truth}");
        let mu = means.iter().sum::<f64>() / trials as f64;
        let spread = means.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / (trials - 1) as f64;
        assert!((spread / est - 1.0).abs() < 0.05, "{spread} against {est}");
    }

    #[test]
    fn the_reference_error_is_pooled_per_flake_pixel() {
        // 4 pixels; pixels 0 and 1 are flake pixels. Variances of the mean per
        // channel: 0.01 (pixel 0), 0.04 (pixel 1), 0.0003 (pixel 2, sky), 0.
        let bg = vec![Vec3::splat(0.1); 4];
        let mut reference = bg.clone();
        reference[0] = Vec3::splat(0.5);
        reference[1] = Vec3::splat(0.3);
        let var = [
            Vec3::splat(0.01),
            Vec3::splat(0.04),
            Vec3::splat(0.0003),
            Vec3::ZERO,
        ];
        let buckets = [0, 2, 2, NO_BUCKET];
        let mut e = ReferenceError::default();
        e.add(shot(&reference, &bg), &var, &buckets, 1.0);
        assert_eq!(e.flake_pixels, 2);
        // Every pixel's variance over the flake pixels: (0.03 + 0.12 + 0.0009) / 6.
        assert!((e.rms() - (0.1509f64 / 6.0).sqrt()).abs() < 1e-6, "{e:?}");
        assert!((e.mean() - 0.15).abs() < 1e-6 && (e.se_max - 0.2).abs() < 1e-6);
        assert!((e.bucket_rms(0).unwrap() - 0.1).abs() < 1e-6);
        assert!((e.bucket_rms(2).unwrap() - (0.1209f64 / 3.0).sqrt()).abs() < 1e-6);
        assert_eq!(e.bucket_rms(1), None);
        // Exposure scales the standard error linearly.
        let mut e2 = ReferenceError::default();
        e2.add(shot(&reference, &bg), &var, &buckets, 2.0);
        assert!((e2.rms() - 2.0 * e.rms()).abs() < 1e-6);
    }

    #[test]
    fn buckets_follow_the_level_count_and_split_the_error() {
        // Seven levels (64^3): near 0-1, mid 2-4, far 5-6 and every widened flake.
        let seven: Vec<u8> = (0..7).map(|l| bucket_of_level(l, 7, false)).collect();
        assert_eq!(seven, [0, 0, 1, 1, 1, 2, 2]);
        assert_eq!(bucket_of_level(6, 7, true), 2);
        assert_eq!(bucket_of_level(0, 7, true), 2);
        assert_eq!(
            (0..3).map(|b| bucket_levels(b, 7)).collect::<Vec<_>>(),
            [
                Some("0-1".to_string()),
                Some("2-4".to_string()),
                Some("5-6 and widened".to_string())
            ]
        );
        // Five levels (16^3): near 0-1, mid 2, far 3-4; three: no mid.
        let five: Vec<u8> = (0..5).map(|l| bucket_of_level(l, 5, false)).collect();
        assert_eq!(five, [0, 0, 1, 2, 2]);
        let three: Vec<u8> = (0..3).map(|l| bucket_of_level(l, 3, false)).collect();
        assert_eq!(three, [0, 0, 2]);
        assert_eq!(bucket_levels(1, 3), None);
        assert_eq!(bucket_levels(2, 1), Some("widened".to_string()));
        // A hand-made frame of 6 pixels: flake pixels 0, 1, 2, 3 (reference 0.5 over
        // 0.1); pixel 4 is sky in the near bucket (a flake's bound covers it), pixel
        // 5 in none. The image is off by 0.1 at 0, 0.2 at 2, 0.3 at 4, 0.4 at 5.
        let bg = vec![Vec3::splat(0.1); 6];
        let mut reference = bg.clone();
        for p in reference.iter_mut().take(4) {
            *p = Vec3::splat(0.5);
        }
        let mut image = reference.clone();
        for (i, d) in [(0, 0.1), (2, 0.2), (4, 0.3), (5, 0.4)] {
            image[i] += Vec3::splat(d);
        }
        let buckets = [0, 0, 2, 2, 0, NO_BUCKET];
        let mut e = BucketErrors::default();
        e.add(&image, shot(&reference, &bg), &buckets, 1.0);
        assert_eq!(e.flake_pixels, [2, 0, 2]);
        // Near: (0.1^2 + 0.3^2) x 3 channels over 2 flake pixels x 3 channels.
        assert!(
            (e.rmse(0).unwrap() - (0.1f64 / 2.0).sqrt()).abs() < 1e-6,
            "{e:?}"
        );
        assert_eq!(e.rmse(1), None);
        assert!(
            (e.rmse(2).unwrap() - (0.04f64 / 2.0).sqrt()).abs() < 1e-6,
            "{e:?}"
        );
    }

    #[test]
    fn identical_images_have_zero_error_and_capped_psnr() {
        let bg = vec![Vec3::splat(0.1); 16];
        let mut img = bg.clone();
        img[3] = Vec3::splat(0.5);
        let m = compare(shot(&img, &bg), shot(&img, &bg), 1.0);
        assert_eq!((m.rmse, m.rmse_flake, m.bias), (0.0, 0.0, 0.0));
        assert_eq!((m.psnr, m.psnr_flake), (PSNR_CAP, PSNR_CAP));
        assert_eq!(m.flake_pixels, 1);
        assert!((m.light_ratio - 1.0).abs() < 1e-12);
    }

    #[test]
    fn errors_match_hand_computation() {
        // 4 pixels; one flake pixel in the reference (0.5 over 0.1), the image has it
        // at 0.3 and a second flake pixel of its own at 0.2.
        let bg = vec![Vec3::splat(0.1); 4];
        let mut reference = bg.clone();
        reference[0] = Vec3::splat(0.5);
        let mut image = bg.clone();
        image[0] = Vec3::splat(0.3);
        image[1] = Vec3::splat(0.2);
        let m = compare(shot(&image, &bg), shot(&reference, &bg), 1.0);
        let mse = (3.0 * 0.04 + 3.0 * 0.01) / 12.0;
        assert!((m.rmse - f64::sqrt(mse)).abs() < 1e-6, "{m:?}");
        // All the error, per flake pixel of the reference (one).
        let mse_flake = (3.0 * 0.04 + 3.0 * 0.01) / 3.0;
        assert!((m.rmse_flake - f64::sqrt(mse_flake)).abs() < 1e-6);
        assert!((m.psnr - 10.0 * (1.0 / mse).log10()).abs() < 1e-4);
        assert_eq!(m.flake_pixels, 1);
        // Smearing the same error over more pixels does not lower it.
        let mut smeared = image.clone();
        smeared[2] = Vec3::splat(0.2);
        let m3 = compare(shot(&smeared, &bg), shot(&reference, &bg), 1.0);
        assert!(m3.rmse_flake > m.rmse_flake);
        // Luminance of grey v is v: bias = (-0.2 + 0.1) / 4.
        assert!((m.bias + 0.025).abs() < 1e-6);
        // Light: image 0.2 + 0.1 = 0.3, reference 0.4.
        assert!((m.light_ratio - 0.75).abs() < 1e-5);
        // Exposure scales errors linearly.
        let m2 = compare(shot(&image, &bg), shot(&reference, &bg), 2.0);
        assert!((m2.rmse - 2.0 * m.rmse).abs() < 1e-6);
    }

    #[test]
    fn flicker_is_zero_when_the_image_changes_like_the_reference() {
        let f0 = vec![Vec3::splat(0.1); 8];
        let mut f1 = f0.clone();
        f1[2] = Vec3::splat(0.4);
        // The image is the reference plus a constant: same changes.
        let g0: Vec<Vec3> = f0.iter().map(|v| *v + 0.05).collect();
        let g1: Vec<Vec3> = f1.iter().map(|v| *v + 0.05).collect();
        let f = flicker(&[&g0, &g1], &[&f0, &f1], 1.0).unwrap();
        assert!(f.flicker < 1e-7, "{f:?}");
        assert!((f.flicker_ratio - 1.0).abs() < 1e-5);
        // An image that jumps where the reference is still flickers.
        let mut h1 = g0.clone();
        h1[5] = Vec3::splat(0.9);
        let f = flicker(&[&g0, &h1], &[&f0, &f0], 1.0).unwrap();
        assert!(f.flicker > 0.1 && f.flicker_ratio > 1e6, "{f:?}");
        assert!(flicker(&[&g0], &[&f0], 1.0).is_none());
    }
}
