//! The study's images other than its plots (those are in `study::chart`): a false-colour
//! difference map ([`heat_map`]), labelled image grids ([`side_by_side`]), the film as
//! an sRGB image ([`film_image`]), PNG output ([`write_png`]) and `%g`-style numbers
//! ([`format_g`]). Their small labels use the crate's own bitmap font ([`font`]) at
//! integer scales.
//!
//! Everything is integer or plain `f64` arithmetic in a fixed order, so the same input
//! gives the same pixels (and the same PNG bytes); nothing here panics on data.

use std::path::Path;

use glam::Vec3;
use image::{Rgb, RgbImage};

use crate::error::{Error, Result};

/// The bitmap font (its own file beside this one, so `study/mod.rs` only names `plot`).
#[path = "font.rs"]
pub mod font;

use font::{ADVANCE, GLYPH_H};

const WHITE: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [25, 25, 25];

// ---------------------------------------------------------------------------------------
// Text

/// Width in pixels of `text` drawn at `scale` (0 counts as 1): glyph cells with one blank
/// column between them and none after the last.
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        n.saturating_mul(ADVANCE)
            .saturating_sub(1)
            .saturating_mul(scale.max(1))
    }
}

/// Height in pixels of a line of text at `scale` (0 counts as 1), descenders included.
pub fn text_height(scale: u32) -> u32 {
    GLYPH_H * scale.max(1)
}

/// Draws `text` with its top-left corner at (`x`, `y`), each font pixel a
/// `scale` x `scale` square (0 counts as 1). Pixels outside the image are dropped.
/// Characters outside printable ASCII draw as `?`.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, colour: [u8; 3], scale: u32) {
    let clip = Rect::of(img);
    draw_text_in(img, clip, x, y, text, colour, scale);
}

fn draw_text_in(
    img: &mut RgbImage,
    clip: Rect,
    x: i32,
    y: i32,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) {
    let clip = clip.intersect(Rect::of(img));
    // i64, so text placed far off the image cannot overflow.
    let s = scale.max(1) as i64;
    let (cx0, cy0, cx1, cy1) = (
        clip.x0 as i64,
        clip.y0 as i64,
        clip.x1 as i64,
        clip.y1 as i64,
    );
    let y = y as i64;
    if y >= cy1 || y + GLYPH_H as i64 * s <= cy0 {
        return;
    }
    let mut gx = x as i64;
    for c in text.chars() {
        if gx >= cx1 {
            break;
        }
        if gx + font::GLYPH_W as i64 * s > cx0 {
            for row in 0..GLYPH_H {
                for col in 0..font::GLYPH_W {
                    if font::pixel(c, col, row) {
                        let px = (gx + col as i64 * s).clamp(cx0, cx1);
                        let py = (y + row as i64 * s).clamp(cy0, cy1);
                        let px1 = (gx + (col as i64 + 1) * s).clamp(cx0, cx1);
                        let py1 = (y + (row as i64 + 1) * s).clamp(cy0, cy1);
                        fill(
                            img, clip, px as i32, py as i32, px1 as i32, py1 as i32, colour,
                        );
                    }
                }
            }
        }
        gx += ADVANCE as i64 * s;
    }
}

// ---------------------------------------------------------------------------------------
// Pixels

/// A half-open pixel rectangle `[x0, x1) x [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn of(img: &RgbImage) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: img.width().min(i32::MAX as u32) as i32,
            y1: img.height().min(i32::MAX as u32) as i32,
        }
    }

    fn intersect(self, o: Rect) -> Rect {
        Rect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        }
    }
}

/// Fills `[x0, x1) x [y0, y1)` within `clip` (and the image).
fn fill(img: &mut RgbImage, clip: Rect, x0: i32, y0: i32, x1: i32, y1: i32, c: [u8; 3]) {
    let r = clip.intersect(Rect::of(img));
    let (xa, xb) = (x0.max(r.x0), x1.min(r.x1));
    let (ya, yb) = (y0.max(r.y0), y1.min(r.y1));
    for y in ya..yb {
        for x in xa..xb {
            img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }
}

// ---------------------------------------------------------------------------------------
// Numbers

/// `v` like C's `%g` with `sig` significant digits: fixed or exponent form, whichever
/// is shorter by C's rule, trailing zeros removed ("0.05", "1e-05" is written "1e-5").
pub fn format_g(v: f64, sig: usize) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let sig = sig.clamp(1, 17);
    let e_form = format!("{:.*e}", sig - 1, v);
    let (mantissa, exp) = e_form.split_once('e').unwrap_or((&e_form, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if exp < -4 || exp >= sig as i32 {
        format!("{}e{}", trim_zeros(mantissa), exp)
    } else {
        let decimals = (sig as i32 - 1 - exp).max(0) as usize;
        trim_zeros(&format!("{v:.decimals$}")).to_string()
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}
// ---------------------------------------------------------------------------------------
// Images

/// Writes `img` as a PNG at `path`, atomically (see [`crate::film::write_atomically`]).
pub fn write_png(img: &RgbImage, path: &Path) -> Result<()> {
    let bytes = crate::film::encode_png(img.as_raw(), img.width(), img.height())
        .map_err(|e| Error::io(path, &std::io::Error::other(e)))?;
    crate::film::write_atomically(path, &bytes)
}

/// The 8-bit sRGB image of a linear film after `exposure`, encoded exactly as
/// [`crate::film::Film::to_srgb8`] does. Pixels missing from `pixels` are black.
pub fn film_image(pixels: &[Vec3], width: u32, height: u32, exposure: f32) -> RgbImage {
    let mut img = RgbImage::new(width, height);
    for (i, out) in img.pixels_mut().enumerate() {
        let p = pixels.get(i).copied().unwrap_or(Vec3::ZERO);
        out.0 = p.to_array().map(|c| {
            let v = crate::film::srgb_encode((c * exposure).clamp(0.0, 1.0));
            (v * 255.0 + 0.5) as u8
        });
    }
    img
}

/// Stops of the heat-map ramp: black, through purple, red, orange and yellow, to white,
/// with luminance rising all the way (close to matplotlib's "inferno", ending in white).
const RAMP: [[u8; 3]; 11] = [
    [0, 0, 0],
    [24, 11, 58],
    [66, 10, 104],
    [106, 23, 110],
    [147, 38, 103],
    [188, 55, 84],
    [221, 81, 58],
    [243, 120, 25],
    [252, 165, 10],
    [246, 215, 70],
    [255, 255, 255],
];

/// The heat-map colour for `t` in `[0, 1]` (values outside clamp; NaN is treated as 1).
pub fn ramp(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 1.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (RAMP.len() - 1) as f32;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f32;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    [0, 1, 2].map(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// Rec. 709 luminance of linear RGB.
fn luminance(v: Vec3) -> f32 {
    0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z
}

/// False-colour map of |test - reference| per pixel (luminance of the absolute
/// difference of linear radiance), black = 0, through a perceptual ramp ([`ramp`]) to
/// white at `max` (values above saturate; NaN differences show white). The map is the
/// top-left `width` x `height` pixels; a colour bar labelled "0", max/2 and max (in `%g`
/// form) is to its right, on white. A `max` that is not positive and finite is replaced
/// by the largest difference (1 if there is none). Missing pixels count as black.
pub fn heat_map(reference: &[Vec3], test: &[Vec3], width: u32, height: u32, max: f32) -> RgbImage {
    let n = width as usize * height as usize;
    let diff: Vec<f32> = (0..n)
        .map(|i| {
            let r = reference.get(i).copied().unwrap_or(Vec3::ZERO);
            let t = test.get(i).copied().unwrap_or(Vec3::ZERO);
            luminance((t - r).abs())
        })
        .collect();
    let max = if max > 0.0 && max.is_finite() {
        max
    } else {
        let m = diff
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0f32, f32::max);
        if m > 0.0 {
            m
        } else {
            1.0
        }
    };

    let ts: u32 = if height >= 300 { 2 } else { 1 };
    let s = ts as i32;
    let th = text_height(ts) as i32;
    let gap = 6 * s;
    let bar_w = 10 * s;
    let labels = [
        format_g(max as f64, 3),
        format_g(max as f64 / 2.0, 3),
        "0".to_string(),
    ];
    let label_w = labels
        .iter()
        .map(|l| text_width(l, ts) as i32)
        .max()
        .unwrap_or(0);
    let out_w = width as i32 + gap + bar_w + 3 * s + label_w + 4 * s;
    let out_h = (height as i32).max(4 * th);
    let mut img = RgbImage::from_pixel(out_w as u32, out_h as u32, Rgb(WHITE));
    for (i, out) in diff.iter().enumerate() {
        let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
        let c = if *out == 0.0 {
            [0, 0, 0]
        } else {
            ramp(out / max)
        };
        img.put_pixel(x, y, Rgb(c));
    }

    // The bar: max at the top, 0 at the bottom, framed so white shows on white.
    let full = Rect::of(&img);
    let bx = width as i32 + gap;
    let (by0, by1) = (th / 2, out_h - 1 - th / 2);
    let bar_h = (by1 - by0).max(1);
    for y in by0..=by1 {
        let t = (by1 - y) as f32 / bar_h as f32;
        fill(&mut img, full, bx, y, bx + bar_w, y + 1, ramp(t));
    }
    let frame = [128, 128, 128];
    fill(&mut img, full, bx - 1, by0 - 1, bx + bar_w + 1, by0, frame);
    fill(
        &mut img,
        full,
        bx - 1,
        by1 + 1,
        bx + bar_w + 1,
        by1 + 2,
        frame,
    );
    fill(&mut img, full, bx - 1, by0 - 1, bx, by1 + 2, frame);
    fill(
        &mut img,
        full,
        bx + bar_w,
        by0 - 1,
        bx + bar_w + 1,
        by1 + 2,
        frame,
    );
    let lx = bx + bar_w + 3 * s;
    let cap_mid = (7 * s) / 2;
    for (label, y) in labels.iter().zip([by0, (by0 + by1) / 2, by1]) {
        draw_text_in(&mut img, full, lx, y - cap_mid, label, INK, ts);
    }
    img
}

/// The labels of a [`side_by_side`] grid whose cells are `cell_width` wide: per label
/// its text scale and lines (scale 2 on one line where it fits, else scale 1 broken
/// at spaces to fit), and the height of the band above every tile (room for the
/// most lines, at least one line at the larger scale).
fn label_layout(labels: &[&str], cell_width: u32) -> (Vec<(u32, Vec<String>)>, u32) {
    let big = if cell_width >= 160 { 2 } else { 1 };
    let room = cell_width.saturating_sub(4);
    let layout: Vec<(u32, Vec<String>)> = labels
        .iter()
        .map(|label| {
            if text_width(label, big) <= room {
                return (big, vec![label.to_string()]);
            }
            let mut lines: Vec<String> = Vec::new();
            for word in label.split(' ').filter(|w| !w.is_empty()) {
                match lines.last_mut() {
                    Some(line) if text_width(&format!("{line} {word}"), 1) <= room => {
                        line.push(' ');
                        line.push_str(word);
                    }
                    _ => lines.push(word.to_string()),
                }
            }
            (1, lines)
        })
        .collect();
    let line_h = |s: u32| text_height(s) + 2 * s;
    let band = layout
        .iter()
        .map(|(s, lines)| lines.len() as u32 * line_h(*s))
        .fold(line_h(big), u32::max)
        + 2;
    (layout, band)
}

/// Tiles labelled images in a grid of `columns` (fewer if there are fewer tiles; 0
/// counts as 1), each scaled up by the integer `zoom` (0 counts as 1) with
/// nearest-neighbour sampling and its label centred in a band above it (broken into
/// lines where it is wider than the cell: `label_layout`). Every cell is
/// the size of the largest zoomed tile (smaller tiles are centred at its top); the image
/// is `columns * cell_width` by `rows * (band + cell_height)`, on white. No tiles give
/// an empty image.
pub fn side_by_side(tiles: &[(String, RgbImage)], columns: u32, zoom: u32) -> RgbImage {
    if tiles.is_empty() {
        return RgbImage::new(0, 0);
    }
    let zoom = zoom.max(1);
    let n = tiles.len() as u32;
    let cols = columns.clamp(1, n);
    let rows = n.div_ceil(cols);
    let cell_w = tiles.iter().map(|(_, t)| t.width()).max().unwrap_or(0) * zoom;
    let cell_h = tiles.iter().map(|(_, t)| t.height()).max().unwrap_or(0) * zoom;
    let labels: Vec<&str> = tiles.iter().map(|(l, _)| l.as_str()).collect();
    let (layout, band) = label_layout(&labels, cell_w);
    let mut img = RgbImage::from_pixel(cols * cell_w, rows * (band + cell_h), Rgb(WHITE));
    for (i, ((_, tile), (s, lines))) in tiles.iter().zip(&layout).enumerate() {
        let (col, row) = (i as u32 % cols, i as u32 / cols);
        let (x0, y0) = (col * cell_w, row * (band + cell_h));
        let cell = Rect {
            x0: x0 as i32,
            y0: y0 as i32,
            x1: (x0 + cell_w) as i32,
            y1: (y0 + band + cell_h) as i32,
        };
        let line_h = (text_height(*s) + 2 * s) as i32;
        let mut ly = cell.y0 + (band as i32 - line_h * lines.len() as i32) / 2 + *s as i32;
        for line in lines {
            let lw = text_width(line, *s) as i32;
            let lx = (cell.x0 + (cell_w as i32 - lw) / 2).max(cell.x0 + 2);
            draw_text_in(&mut img, cell, lx, ly, line, INK, *s);
            ly += line_h;
        }
        let tx = x0 + (cell_w - tile.width() * zoom) / 2;
        let ty = y0 + band;
        for y in 0..tile.height() * zoom {
            for x in 0..tile.width() * zoom {
                let p = *tile.get_pixel(x / zoom, y / zoom);
                img.put_pixel(tx + x, ty + y, p);
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn format_g_matches_c() {
        assert_eq!(format_g(0.0, 6), "0");
        assert_eq!(format_g(0.05, 6), "0.05");
        assert_eq!(format_g(0.025, 6), "0.025");
        assert_eq!(format_g(1e-5, 6), "1e-5");
        assert_eq!(format_g(123456.0, 6), "123456");
        assert_eq!(format_g(1234567.0, 6), "1.23457e6");
        assert_eq!(format_g(0.1 + 0.2, 6), "0.3");
        assert_eq!(format_g(9.9999999, 3), "10");
    }

    #[test]
    fn heat_map_of_identical_inputs_is_zero_colour() {
        let (w, h) = (37u32, 23u32);
        let px: Vec<Vec3> = (0..w * h)
            .map(|i| Vec3::new(i as f32 * 0.01, 0.5, (i % 7) as f32))
            .collect();
        let img = heat_map(&px, &px, w, h, 0.1);
        assert!(img.width() > w && img.height() >= h);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(img.get_pixel(x, y).0, [0, 0, 0]);
            }
        }
        // Something is drawn in the bar and its labels.
        assert!(count(&img, INK) > 0);
        assert!(count(&img, [255, 255, 255]) > 0);
    }

    #[test]
    fn heat_map_saturates_and_scales() {
        let (w, h) = (4u32, 1u32);
        let r = vec![Vec3::ZERO; 4];
        let t = vec![
            Vec3::splat(0.0),
            Vec3::splat(0.05),
            Vec3::splat(0.1),
            Vec3::splat(5.0),
        ];
        let img = heat_map(&r, &t, w, h, 0.1);
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(
            img.get_pixel(1, 0).0,
            ramp(luminance(Vec3::splat(0.05)) / 0.1)
        );
        assert_eq!(img.get_pixel(2, 0).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(3, 0).0, [255, 255, 255]);
        // Bad max and missing pixels do not panic.
        let img = heat_map(&r, &t[..1], 8, 8, f32::NAN);
        assert_eq!(img.get_pixel(7, 7).0, [0, 0, 0]);
        let _ = heat_map(&[], &[], 0, 0, 0.0);
        // The ramp's luminance rises.
        let lum = |c: [u8; 3]| 2126 * c[0] as u32 + 7152 * c[1] as u32 + 722 * c[2] as u32;
        for i in 0..100 {
            assert!(lum(ramp(i as f32 / 100.0)) <= lum(ramp((i + 1) as f32 / 100.0)));
        }
    }

    #[test]
    fn side_by_side_size_and_placement() {
        let tile = |c: u8, w: u32, h: u32| RgbImage::from_pixel(w, h, Rgb([c, 0, 0]));
        let tiles: Vec<(String, RgbImage)> = (0..5)
            .map(|i| (format!("tile {i}"), tile(10 + i as u8, 20, 12)))
            .collect();
        for (cols, zoom) in [(3, 4), (2, 1), (5, 9), (1, 2)] {
            let img = side_by_side(&tiles, cols, zoom);
            let rows = 5u32.div_ceil(cols);
            let names: Vec<&str> = tiles.iter().map(|(l, _)| l.as_str()).collect();
            let (_, band) = label_layout(&names, 20 * zoom);
            assert_eq!(
                img.dimensions(),
                (cols * 20 * zoom, rows * (12 * zoom + band))
            );
            // Tile 4's zoomed pixels fill its cell under the band.
            let (col, row) = (4 % cols, 4 / cols);
            let (x0, y0) = (col * 20 * zoom, row * (12 * zoom + band) + band);
            for (x, y) in [(0, 0), (20 * zoom - 1, 12 * zoom - 1)] {
                assert_eq!(img.get_pixel(x0 + x, y0 + y).0, [14, 0, 0]);
            }
            // Labels are drawn in the band.
            assert!(count(&img, INK) > 0);
        }
        assert_eq!(
            side_by_side(&tiles, 9, 0).dimensions(),
            (
                100,
                12 + label_layout(&["tile 0", "tile 1", "tile 2", "tile 3", "tile 4"], 20).1
            )
        );
        assert_eq!(side_by_side(&[], 3, 2).dimensions(), (0, 0));
        // A label wider than its cell is broken into lines that fit.
        let long = "improved resolution=32 lod_bias=-1 max_entries=32 gamma=0.6 step=1";
        let (layout, band) = label_layout(&[long, "short"], 200);
        assert_eq!(layout[0].0, 1);
        assert!(layout[0].1.len() >= 2);
        assert!(layout[0].1.iter().all(|l| text_width(l, 1) <= 196));
        assert_eq!(layout[0].1.join(" "), long);
        assert_eq!(layout[1], (2, vec!["short".to_string()]));
        assert!(band >= layout[0].1.len() as u32 * text_height(1));
    }

    #[test]
    fn film_image_matches_film_encoding() {
        let mut film = crate::film::Film::new(5, 3);
        for (i, p) in film.pixels.iter_mut().enumerate() {
            *p = Vec3::new(i as f32 * 0.07, 0.3, 2.0 - i as f32 * 0.1);
        }
        let img = film_image(&film.pixels, 5, 3, 1.7);
        assert_eq!(img.as_raw(), &film.to_srgb8(1.7));
    }

    #[test]
    fn text_width_matches_ink() {
        for text in [
            "H",
            "Hello, World!",
            "1e-3 0.01 10",
            "|_|",
            "MWM",
            "a\u{e9}b",
        ] {
            for scale in [1, 2, 3] {
                let w = text_width(text, scale);
                let mut img = RgbImage::from_pixel(w + 20, 40, Rgb(WHITE));
                draw_text(&mut img, 10, 5, text, INK, scale);
                let xs: Vec<u32> = img
                    .enumerate_pixels()
                    .filter(|(_, _, p)| p.0 == INK)
                    .map(|(x, _, _)| x)
                    .collect();
                let (lo, hi) = (*xs.iter().min().unwrap(), *xs.iter().max().unwrap());
                assert!(lo >= 10 && hi < 10 + w, "{text:?} at {scale}");
                // Exactly: from the first glyph's leftmost ink to the last one's rightmost.
                let ink_cols = |c: char| {
                    let cols: Vec<u32> = (0..font::GLYPH_W)
                        .filter(|&x| (0..GLYPH_H).any(|y| font::pixel(c, x, y)))
                        .collect();
                    (cols[0], *cols.last().unwrap())
                };
                let first = ink_cols(text.chars().next().unwrap()).0;
                let last = ink_cols(text.chars().last().unwrap()).1;
                assert_eq!(lo, 10 + first * scale, "{text:?} at {scale}");
                assert_eq!(
                    hi + 1,
                    10 + w - (font::GLYPH_W - 1 - last) * scale,
                    "{text:?}"
                );
            }
        }
        assert_eq!(text_width("", 2), 0);
        assert_eq!(text_width("ab", 0), text_width("ab", 1));
        // Text off the image is clipped, not a panic.
        let mut img = RgbImage::new(4, 4);
        draw_text(&mut img, -100, -3, "clipped", INK, 3);
        draw_text(&mut img, i32::MAX - 5, i32::MIN, "x", INK, 1000);
    }
}
