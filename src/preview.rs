//! `snowfall preview DIR`: an animated GIF of a rendered shot at its fps and a
//! contact sheet of every Nth frame, each tile labelled with its frame number. Reads
//! the folder's `.snowfall-scene` marker for the file-name pattern and the fps, and
//! PNG (8- or 16-bit, with or without alpha) and EXR frames (EXR colour is linear
//! after the exposure: it goes through the sRGB encoding; frames with alpha are
//! shown over black). GIF through the `image` crate's encoder; no ffmpeg.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use image::{Rgb, RgbImage, RgbaImage};

use crate::error::{Error, Result};
use crate::output::{Marker, MARKER};

/// Tiles per row of the contact sheet.
const SHEET_COLUMNS: u32 = 4;

#[derive(Debug, clap::Args)]
pub struct PreviewArgs {
    /// A folder a render wrote (it holds a .snowfall-scene marker).
    pub dir: PathBuf,
    /// The animated GIF. Default: DIR/preview.gif.
    #[arg(long, value_name = "FILE")]
    pub gif: Option<PathBuf>,
    /// The contact sheet (PNG). Default: DIR/sheet.png.
    #[arg(long, value_name = "FILE")]
    pub sheet: Option<PathBuf>,
    /// Put every Nth frame on the sheet, 1 to 100000. Default: at most 16 tiles.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub every: Option<String>,
    /// Width of the GIF and of each tile in pixels, 16 to 4096 (the height keeps the
    /// frames' aspect). Default: 320.
    #[arg(long, value_name = "W", allow_hyphen_values = true)]
    pub width: Option<String>,
    /// Print no summary.
    #[arg(long)]
    pub quiet: bool,
}

/// What a preview wrote.
#[derive(Debug, Clone)]
pub struct PreviewSummary {
    pub frames: usize,
    pub tiles: usize,
    pub gif: PathBuf,
    pub sheet: PathBuf,
    pub delay_cs: u16,
    pub reading: Duration,
    pub gif_time: Duration,
    pub sheet_time: Duration,
}

impl PreviewSummary {
    pub fn report(&self) -> String {
        format!(
            "preview: {} frame(s) into {} ({} cs a frame) and {} tile(s) into {}\nphases: reading {:.2} s, gif {:.2} s, sheet {:.2} s",
            self.frames,
            self.gif.display(),
            self.delay_cs,
            self.tiles,
            self.sheet.display(),
            self.reading.as_secs_f64(),
            self.gif_time.as_secs_f64(),
            self.sheet_time.as_secs_f64()
        )
    }
}

/// The GIF delay of a frame at `fps`, in hundredths of a second (at least 1).
pub fn delay_cs(fps: f32) -> u16 {
    (100.0 / fps as f64).round().clamp(1.0, 65535.0) as u16
}

/// `snowfall preview`: checks the flags, then writes the GIF and the sheet.
pub fn preview(args: PreviewArgs) -> Result<()> {
    let whole = |text: &str, range: std::ops::RangeInclusive<u32>, flag: &str, what: &str| {
        text.trim()
            .parse::<u32>()
            .ok()
            .filter(|n| range.contains(n))
            .ok_or_else(|| {
                Error::input(format!(
                    "'{}'; allowed: {what} from {} to {}",
                    crate::error::clip(text),
                    range.start(),
                    range.end()
                ))
                .at(flag)
            })
    };
    let width = match args.width.as_deref() {
        Some(t) => whole(t, 16..=4096, "--width", "a width in pixels")?,
        None => 320,
    };
    let every = args
        .every
        .as_deref()
        .map(|t| whole(t, 1..=100_000, "--every", "a whole number"))
        .transpose()?;
    let gif = args.gif.unwrap_or_else(|| args.dir.join("preview.gif"));
    let sheet = args.sheet.unwrap_or_else(|| args.dir.join("sheet.png"));
    for (path, flag) in [(&gif, "--gif"), (&sheet, "--sheet")] {
        crate::output::check_out_file(path, flag)?;
    }
    let summary = write_previews(&args.dir, &gif, &sheet, every, width)?;
    if !args.quiet {
        eprintln!("{}", summary.report());
    }
    Ok(())
}

/// The frames of the shot in `dir`, by number, as its marker's pattern names them
/// (for several methods, those of the first method found by name).
pub fn shot_frames(dir: &Path) -> Result<(Marker, Vec<(u32, PathBuf)>)> {
    let allowed = "allowed: a folder that snowfall render wrote";
    let marker = match crate::output::read_marker(dir)? {
        Some(Ok(m)) => m,
        Some(Err(problem)) => {
            return Err(Error::input(format!("{}; {allowed}", problem.describe())).in_file(dir))
        }
        None => {
            return Err(Error::input(format!("holds no {MARKER} marker; {allowed}")).in_file(dir))
        }
    };
    // `frame_NNNN.png` and `snow.####_<method>.exr` alike: the text before the number,
    // the number, and the text after it (with a method's name where `<method>` is).
    let pattern = marker.pattern.replace('N', "#");
    let (folder, file) = match pattern.rsplit_once('/') {
        Some((f, n)) => (f.to_string(), n.to_string()),
        None => (String::new(), pattern.clone()),
    };
    let start = file.find(['#', '%']).unwrap_or(0);
    let prefix = &file[..start];
    let after = file[start..].trim_start_matches('#');
    let after = match after.strip_prefix('%') {
        Some(rest) => rest
            .trim_start_matches(|c: char| c.is_ascii_digit())
            .trim_start_matches('d'),
        None => after,
    };
    let (before_method, after_method) = match after.split_once("<method>") {
        Some((a, b)) => (a, Some(b)),
        None => (after, None),
    };
    let folder_path = dir.join(&folder);
    let entries = std::fs::read_dir(&folder_path).map_err(|e| Error::io(&folder_path, &e))?;
    let mut found: Vec<(String, u32, PathBuf)> = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(prefix) else {
            continue;
        };
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        let Ok(number) = digits.parse::<u32>() else {
            continue;
        };
        let Some(rest) = rest[digits.len()..].strip_prefix(before_method) else {
            continue;
        };
        let method = match after_method {
            None if rest.is_empty() => String::new(),
            None => continue,
            Some(tail) => match rest.strip_suffix(tail) {
                Some(m) if !m.is_empty() && m.chars().all(|c| c.is_ascii_lowercase()) => {
                    m.to_string()
                }
                _ => continue,
            },
        };
        found.push((method, number, entry.path()));
    }
    found.sort();
    let first_method = found.first().map(|f| f.0.clone()).unwrap_or_default();
    let frames = found
        .into_iter()
        .filter(|f| f.0 == first_method)
        .map(|(_, n, p)| (n, p))
        .collect();
    Ok((marker, frames))
}

/// One frame file as 8-bit sRGB, over black where it has alpha.
pub fn read_frame(path: &Path) -> Result<RgbImage> {
    let bytes = crate::files::read_capped(path, crate::flake::obj::MAX_FILE_BYTES)
        .map_err(|why| Error::input(why).in_file(path))?;
    let unreadable = || Error::input("is not a readable PNG or EXR frame").in_file(path);
    if path.extension().is_some_and(|e| e == "exr") {
        let (w, h, channels) = crate::film::read_exr(&bytes).ok_or_else(unreadable)?;
        let get = |name: &str| channels.iter().find(|(n, _)| n == name).map(|c| &c.1);
        let (Some(r), Some(g), Some(b)) = (get("R"), get("G"), get("B")) else {
            return Err(unreadable());
        };
        let encode = |v: f32| (crate::film::srgb_encode(v.clamp(0.0, 1.0)) * 255.0 + 0.5) as u8;
        let mut img = RgbImage::new(w, h);
        for (i, p) in img.pixels_mut().enumerate() {
            // Premultiplied colour: over black as it is.
            *p = Rgb([encode(r[i]), encode(g[i]), encode(b[i])]);
        }
        return Ok(img);
    }
    let decoded = image::load_from_memory(&bytes).map_err(|_| unreadable())?;
    let rgba: RgbaImage = decoded.to_rgba8();
    let mut img = RgbImage::new(rgba.width(), rgba.height());
    for (p, q) in img.pixels_mut().zip(rgba.pixels()) {
        let a = q.0[3] as u32;
        *p = Rgb([0, 1, 2].map(|c| ((q.0[c] as u32 * a + 127) / 255) as u8));
    }
    Ok(img)
}

/// Writes the GIF of every frame of the shot in `dir` and the sheet of every
/// `every`-th (default: at most 16 tiles), both `width` pixels wide (each tile).
pub fn write_previews(
    dir: &Path,
    gif: &Path,
    sheet: &Path,
    every: Option<u32>,
    width: u32,
) -> Result<PreviewSummary> {
    let start = Instant::now();
    let (marker, frames) = shot_frames(dir)?;
    if frames.is_empty() {
        return Err(Error::input(format!(
            "holds no frames named like {}; allowed: a folder with at least one frame",
            marker.pattern
        ))
        .in_file(dir));
    }
    let every = every
        .unwrap_or_else(|| (frames.len() as u32).div_ceil(16))
        .max(1);
    let mut images = Vec::with_capacity(frames.len());
    for (_, path) in &frames {
        let img = read_frame(path)?;
        let height = ((img.height() as u64 * width as u64) as f64 / img.width() as f64)
            .round()
            .max(1.0) as u32;
        images.push(image::imageops::resize(
            &img,
            width,
            height,
            image::imageops::FilterType::Triangle,
        ));
    }
    let reading = start.elapsed();

    // The GIF: every frame, looping, at the shot's fps (GIF counts hundredths).
    let t = Instant::now();
    let cs = delay_cs(marker.fps);
    let mut bytes = Vec::new();
    {
        let mut encoder = image::codecs::gif::GifEncoder::new_with_speed(&mut bytes, 10);
        let gif_err = |e: image::ImageError| Error::io(gif, &std::io::Error::other(e));
        encoder
            .set_repeat(image::codecs::gif::Repeat::Infinite)
            .map_err(gif_err)?;
        for img in &images {
            let rgba = image::DynamicImage::ImageRgb8(img.clone()).to_rgba8();
            let delay = image::Delay::from_numer_denom_ms(cs as u32 * 10, 1);
            encoder
                .encode_frame(image::Frame::from_parts(rgba, 0, 0, delay))
                .map_err(gif_err)?;
        }
    }
    if let Some(parent) = gif.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, &e))?;
    }
    crate::film::write_atomically(gif, &bytes)?;
    let gif_time = t.elapsed();

    // The sheet: every Nth frame, labelled with its number.
    let t = Instant::now();
    let tiles: Vec<(String, RgbImage)> = frames
        .iter()
        .zip(images)
        .step_by(every as usize)
        .map(|((n, _), img)| (format!("frame {n}"), img))
        .collect();
    let img = crate::study::plot::side_by_side(&tiles, SHEET_COLUMNS, 1);
    if let Some(parent) = sheet.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, &e))?;
    }
    crate::study::plot::write_png(&img, sheet)?;
    Ok(PreviewSummary {
        frames: frames.len(),
        tiles: tiles.len(),
        gif: gif.to_path_buf(),
        sheet: sheet.to_path_buf(),
        delay_cs: cs,
        reading,
        gif_time,
        sheet_time: t.elapsed(),
    })
}
