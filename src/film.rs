//! The film: linear f32 radiance per pixel (and, when asked for, the flakes' coverage,
//! depth and level per pixel), exposure, sRGB 8- and 16-bit encoding, and frames
//! written atomically (a temporary file in the same folder, then a rename, so a
//! reader never sees a half-written frame): PNG (8- or 16-bit sRGB, with straight
//! alpha over a transparent background) and OpenEXR (linear radiance after the
//! exposure, premultiplied RGBA, half or float, ZIP compression, with the extra
//! channels `Z`, `snowfall.level` and `snowfall.coverage`).
//!
//! EXR goes through the `exr` crate itself rather than `image`'s `exr` feature:
//! `image` writes only 32-bit RGB(A), not half floats nor extra channels.

use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};

#[derive(Debug, Clone)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    /// Row-major, top row first. Over the sky: the radiance seen. Transparent
    /// ([`Film::transparent`]): the flakes' own light, premultiplied by their coverage.
    pub pixels: Vec<Vec3>,
    /// Whether `pixels` leave the background out (`output.background = "transparent"`).
    pub transparent: bool,
    /// Per pixel, the flakes' coverage: 1 minus the transmittance through every flake
    /// along the ray (the volume march), or its average over the pixel's samples (the
    /// geometry renderer). Empty unless the render was asked for it.
    pub coverage: Vec<f32>,
    /// Per pixel, the camera distance (metres) where the accumulated opacity first
    /// reaches 0.5, +inf where it never does (the geometry renderer: where half the
    /// pixel's samples have hit a triangle). Empty unless asked for.
    pub depth: Vec<f32>,
    /// Per pixel, the level of detail of the flake that covers most of the pixel, -1
    /// where none does. Empty unless asked for.
    pub level: Vec<i32>,
}

/// Which per-pixel values beyond the colour a render keeps (see [`Film`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Extras {
    /// Leave the background out of the colour.
    pub transparent: bool,
    pub coverage: bool,
    pub depth: bool,
    pub level: bool,
}

/// The kind of file a frame is written as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// 8-bit sRGB PNG (RGBA when transparent).
    Png8,
    /// 16-bit sRGB PNG (RGBA when transparent).
    Png16,
    /// OpenEXR with half-float colour and alpha.
    ExrHalf,
    /// OpenEXR with 32-bit float colour and alpha.
    ExrFloat,
}

/// How a frame is written: the file kind, the exposure, and which extra EXR
/// channels go in (`Z`, `snowfall.level`, `snowfall.coverage`). The film module knows
/// no config; `crate::output::encoding` fills this from `[output]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoding {
    pub kind: FileKind,
    pub exposure: f32,
    pub depth: bool,
    pub level: bool,
    pub coverage: bool,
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
            transparent: false,
            coverage: Vec::new(),
            depth: Vec::new(),
            level: Vec::new(),
        }
    }

    /// The alpha of pixel `i`: its coverage over a transparent background, 1 over the sky.
    pub fn alpha(&self, i: usize) -> f32 {
        if self.transparent {
            self.coverage.get(i).copied().unwrap_or(0.0)
        } else {
            1.0
        }
    }

    /// sRGB samples scaled to `max` (255 or 65535) after `exposure`, RGB or, over a
    /// transparent background, RGBA with straight (unpremultiplied) colour and linear
    /// alpha.
    fn to_srgb(&self, exposure: f32, max: f32) -> Vec<u16> {
        let channels = if self.transparent { 4 } else { 3 };
        let mut out = Vec::with_capacity(self.pixels.len() * channels);
        for (i, p) in self.pixels.iter().enumerate() {
            let alpha = self.alpha(i).clamp(0.0, 1.0);
            let straight = if !self.transparent {
                *p
            } else if alpha > 0.0 {
                *p / alpha
            } else {
                Vec3::ZERO
            };
            for c in straight.to_array() {
                let v = srgb_encode((c * exposure).clamp(0.0, 1.0));
                out.push((v * max + 0.5) as u16);
            }
            if self.transparent {
                out.push((alpha * max + 0.5) as u16);
            }
        }
        out
    }

    /// Writes the frame at `path` as `encoding` says (atomically, like
    /// [`Film::write_png`]): 8-bit PNG (exactly `write_png`'s bytes over the sky),
    /// 16-bit PNG, or EXR.
    pub fn write_frame(&self, path: &Path, encoding: &Encoding) -> Result<()> {
        let bytes = match encoding.kind {
            FileKind::Png8 if !self.transparent => {
                return self.write_png(path, encoding.exposure);
            }
            FileKind::Png8 => {
                let rgba: Vec<u8> = self
                    .to_srgb(encoding.exposure, 255.0)
                    .into_iter()
                    .map(|v| v as u8)
                    .collect();
                encode_image(
                    &rgba,
                    self.width,
                    self.height,
                    image::ExtendedColorType::Rgba8,
                )
            }
            FileKind::Png16 => {
                let samples = self.to_srgb(encoding.exposure, 65535.0);
                let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_ne_bytes()).collect();
                let colour = if self.transparent {
                    image::ExtendedColorType::Rgba16
                } else {
                    image::ExtendedColorType::Rgb16
                };
                encode_image(&bytes, self.width, self.height, colour)
            }
            FileKind::ExrHalf | FileKind::ExrFloat => self.encode_exr(encoding),
        };
        let bytes = bytes.map_err(|e| Error::io(path, &std::io::Error::other(e)))?;
        write_atomically(path, &bytes)
    }

    /// The frame as EXR bytes: linear RGB after the exposure, premultiplied by A (the
    /// coverage over a transparent background, 1 over the sky), in half or float as
    /// `encoding.kind` says, then the extra channels it asks for (always 32-bit float:
    /// a level or a distance in metres must not round), ZIP compression.
    pub fn encode_exr(&self, encoding: &Encoding) -> std::result::Result<Vec<u8>, String> {
        use exr::prelude::*;
        let exposure = encoding.exposure;
        let n = self.pixels.len();
        let half = encoding.kind == FileKind::ExrHalf;
        let samples = |values: Vec<f32>| {
            if half {
                // Clamped to the largest half (65504): a brighter value is white, not
                // the infinity the conversion would round it to.
                FlatSamples::F16(
                    values
                        .into_iter()
                        .map(|v| f16::from_f32(v.min(f32::from(f16::MAX))))
                        .collect(),
                )
            } else {
                FlatSamples::F32(values)
            }
        };
        let colour = |c: usize| self.pixels.iter().map(|p| p[c] * exposure).collect();
        let mut list: Vec<AnyChannel<FlatSamples>> = vec![
            AnyChannel::new("R", samples(colour(0))),
            AnyChannel::new("G", samples(colour(1))),
            AnyChannel::new("B", samples(colour(2))),
            AnyChannel::new("A", samples((0..n).map(|i| self.alpha(i)).collect())),
        ];
        let level: Vec<f32> = if encoding.level {
            self.level.iter().map(|&l| l as f32).collect()
        } else {
            Vec::new()
        };
        let extras = [
            (encoding.depth, "Z", &self.depth),
            (encoding.level, "snowfall.level", &level),
            (encoding.coverage, "snowfall.coverage", &self.coverage),
        ];
        for (wanted, name, values) in extras {
            if !wanted {
                continue;
            }
            if values.len() != n {
                return Err(format!("the film holds no {name} channel"));
            }
            list.push(AnyChannel::new(name, FlatSamples::F32(values.clone())));
        }
        let layer = Layer::new(
            (self.width as usize, self.height as usize),
            LayerAttributes::default(),
            Encoding::SMALL_LOSSLESS,
            AnyChannels::sort(list.into()),
        );
        let mut buf = std::io::Cursor::new(Vec::new());
        Image::from_layer(layer)
            .write()
            .to_buffered(&mut buf)
            .map_err(|e| e.to_string())?;
        Ok(buf.into_inner())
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
    encode_image(rgb, width, height, image::ExtendedColorType::Rgb8)
}

/// PNG bytes of an image of `colour` samples (16-bit ones in native byte order).
fn encode_image(
    samples: &[u8],
    width: u32,
    height: u32,
    colour: image::ExtendedColorType,
) -> std::result::Result<Vec<u8>, String> {
    let mut buf = Vec::new();
    let enc = image::codecs::png::PngEncoder::new(&mut buf);
    image::ImageEncoder::write_image(enc, samples, width, height, colour)
        .map_err(|e| e.to_string())?;
    Ok(buf)
}

/// An EXR file's size and its channels, each by name with its samples as f32
/// (row-major, top row first).
pub type ExrChannels = (u32, u32, Vec<(String, Vec<f32>)>);

/// The channels of the EXR `bytes`, or `None` if they are not a complete
/// single-part flat EXR.
pub fn read_exr(bytes: &[u8]) -> Option<ExrChannels> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .pedantic()
        .from_buffered(std::io::Cursor::new(bytes))
        .ok()?;
    let layer = image.layer_data;
    let size = layer.size;
    let channels = layer
        .channel_data
        .list
        .into_iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    Some((size.0 as u32, size.1 as u32, channels))
}

/// This machine's host name, as temporary files and frame claims carry it: the
/// kernel's (`/proc/sys/kernel/hostname`), else `$HOSTNAME`, else `localhost`, with
/// every character other than letters, digits, `.`, `-` and `_` made `_` (a `~`
/// never appears in it).
pub fn host_name() -> &'static str {
    static HOST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    HOST.get_or_init(|| {
        let raw = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok())
            .unwrap_or_default();
        let name: String = raw
            .trim()
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if name.is_empty() {
            "localhost".into()
        } else {
            name
        }
    })
}

/// The temporary file [`write_atomically`] writes `path` through, unique to this
/// writer: `.NAME~HOST~PID~N.partial` beside it (N counts this process's writes), so
/// that any number of processes on any number of machines may write the same file at
/// once and none ever removes or renames another's temporary.
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(
        ".{file_name}~{}~{}~{n}.partial",
        host_name(),
        std::process::id()
    ))
}

/// A temporary file name of [`temp_path`] taken apart: the file it stands for, and
/// the host and process that write it (`None` for the `.NAME.partial` of earlier
/// versions, which carries neither).
pub fn parse_temp_name(name: &str) -> Option<(String, Option<(String, u32)>)> {
    let inner = name.strip_prefix('.')?.strip_suffix(".partial")?;
    let mut parts = inner.rsplitn(4, '~');
    let (seq, pid, host, file) = (parts.next()?, parts.next(), parts.next(), parts.next());
    match (pid, host, file) {
        (Some(pid), Some(host), Some(file))
            if seq.parse::<u64>().is_ok() && !host.is_empty() && !file.is_empty() =>
        {
            let pid = pid.parse::<u32>().ok()?;
            Some((file.to_string(), Some((host.to_string(), pid))))
        }
        _ if !inner.contains('~') && !inner.is_empty() => Some((inner.to_string(), None)),
        _ => None,
    }
}

/// Makes a new temporary file beside `path` ([`temp_path`]) and opens it for
/// writing: a name that something else already holds (a folder squatting on it, a
/// file of another run) is passed over for the next. An error names the temporary
/// file, not `path`.
pub fn create_temp(path: &Path) -> Result<(std::path::PathBuf, std::fs::File)> {
    let mut last = None;
    for _ in 0..64 {
        let tmp = temp_path(path);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(tmp),
            Err(e) => {
                return Err(crate::error::Error {
                    message: format!(
                        "cannot make a temporary file: {}",
                        crate::error::os_message(&e)
                    ),
                    ..crate::error::Error::io(&tmp, &e)
                })
            }
        }
    }
    let tmp = last.unwrap_or_else(|| temp_path(path));
    Err(crate::error::Error {
        message: "cannot make a temporary file: 64 names in a row are taken".into(),
        ..crate::error::Error::io(&tmp, &std::io::Error::other("taken"))
    })
}

/// Writes `bytes` to a temporary file beside `path` ([`temp_path`]: its name is
/// this writer's own), syncs it, and renames it into place. Two writers of the same
/// bytes leave the same file; a reader never sees a half-written one.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let (tmp, mut f) = create_temp(path)?;
    let result = (|| {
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

    #[test]
    fn temporary_names_carry_their_writer() {
        let t = temp_path(Path::new("out/frame_0003.png"));
        let name = t.file_name().unwrap().to_str().unwrap();
        let (file, writer) = parse_temp_name(name).unwrap();
        assert_eq!(file, "frame_0003.png");
        assert_eq!(writer, Some((host_name().to_string(), std::process::id())));
        assert_ne!(temp_path(Path::new("a.png")), temp_path(Path::new("a.png")));
        assert_eq!(
            parse_temp_name(".frame_0003.png.partial"),
            Some(("frame_0003.png".into(), None))
        );
        assert_eq!(
            parse_temp_name(".snow.1001.exr~node-7.cluster~4242~0.partial"),
            Some((
                "snow.1001.exr".into(),
                Some(("node-7.cluster".into(), 4242))
            ))
        );
        for other in [
            "frame_0003.png",
            ".x~h~p~0.partial",
            "..partial",
            ".a~b.partial",
        ] {
            assert_eq!(parse_temp_name(other), None, "{other}");
        }
        assert!(!host_name().is_empty() && !host_name().contains('~'));
    }
}
