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

/// PSNR of a mean squared error on a peak of 1, capped at [`PSNR_CAP`].
pub fn psnr(mse: f64) -> f64 {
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

/// One image against its reference.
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
        let touched = ((reference.pixels[i] - reference.background[i]) * exposure)
            .abs()
            .max_element()
            > FLAKE_EPS;
        flake_pixels += touched as usize;
    }
    let mse = sq / (3 * n.max(1)) as f64;
    // No flake in the reference: the error per pixel of the image.
    let per_flake_pixel = (3 * flake_pixels.max(1).min(n.max(1))) as f64;
    let mse_flake = sq / per_flake_pixel;
    let rmse_flake_box = BOXES.map(|b| {
        (block_squared_error(image.pixels, reference.pixels, image.width, b, exposure)
            / per_flake_pixel)
            .sqrt()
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
