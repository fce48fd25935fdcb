//! The film: linear f32 radiance per pixel, exposure, sRGB 8-bit encoding, and PNG
//! frames written atomically (a temporary file in the same folder, then a rename, so a
//! reader never sees a half-written frame).

use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};

#[derive(Debug, Clone)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    /// Row-major, top row first.
    pub pixels: Vec<Vec3>,
}

/// The sRGB transfer function on a linear value in `[0, 1]`.
pub fn srgb_encode(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

impl Film {
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
        }
    }

    /// 8-bit sRGB bytes after `exposure` (values above 1 clip).
    pub fn to_srgb8(&self, exposure: f32) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.pixels.len() * 3);
        for p in &self.pixels {
            for c in p.to_array() {
                let v = srgb_encode((c * exposure).clamp(0.0, 1.0));
                out.push((v * 255.0 + 0.5) as u8);
            }
        }
        out
    }

    /// Writes the film as an 8-bit sRGB PNG at `path`, after multiplying the linear
    /// radiance by `exposure`. The bytes go to a temporary file beside `path` that is
    /// renamed into place, so `path` is never half-written.
    ///
    /// ```
    /// let mut film = snowfall::Film::new(4, 2);
    /// film.pixels[0] = glam::Vec3::ONE; // linear white
    /// let path = std::env::temp_dir().join("snowfall-doc-film.png");
    /// film.write_png(&path, 1.0)?;
    /// assert!(std::fs::metadata(&path).is_ok_and(|m| m.len() > 0));
    /// # Ok::<(), snowfall::Error>(())
    /// ```
    pub fn write_png(&self, path: &Path, exposure: f32) -> Result<()> {
        let bytes = encode_png(&self.to_srgb8(exposure), self.width, self.height)
            .map_err(|e| Error::io(path, &std::io::Error::other(e)))?;
        write_atomically(path, &bytes)
    }
}

/// PNG bytes of an 8-bit RGB image.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> std::result::Result<Vec<u8>, String> {
    let mut buf = Vec::new();
    let enc = image::codecs::png::PngEncoder::new(&mut buf);
    image::ImageEncoder::write_image(enc, rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(buf)
}

/// Writes `bytes` to a temporary file beside `path`, syncs it, and renames it into place.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{file_name}.partial"));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, &e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_endpoints_and_monotone() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.4614).abs() < 1e-3);
        let mut prev = -1.0;
        for i in 0..=1000 {
            let v = srgb_encode(i as f32 / 1000.0);
            assert!(v >= prev);
            prev = v;
        }
    }

    #[test]
    fn png_roundtrip_and_atomic_write() {
        let dir = std::env::temp_dir().join(format!("snowfall-film-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut film = Film::new(3, 2);
        film.pixels[1] = Vec3::new(1.0, 0.5, 0.0);
        let path = dir.join("f.png");
        film.write_png(&path, 1.0).unwrap();
        let img = image::load_from_memory(&std::fs::read(&path).unwrap())
            .unwrap()
            .to_rgb8();
        assert_eq!(img.dimensions(), (3, 2));
        assert_eq!(img.get_pixel(1, 0).0, [255, 188, 0]);
        let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
