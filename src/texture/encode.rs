//! A compact binary file for one texture level (`.snowtex`, what `snowfall inspect
//! --write` writes): only the data a renderer cannot rebuild. The sparse brick map,
//! the occupancy bits, the peak density, the most entries per voxel and the basic
//! type's direction set (and so its exponent `m`) are rebuilt on decode, exactly as
//! the level builders derive them, so a decoded level answers every lookup with the
//! same bits as the level that was encoded.
//!
//! # Versions
//!
//! Version 1 (magic `SNOWTEX1`) holds a float level, laid out below; version 2
//! (`SNOWTEX2`) a quantised one (`texture.storage = "quantized"`, docs/method.md
//! §17), laid out at `encode_quantized`: the same header, then the method's
//! prelude, the stored bricks, the scales, the palette and the code ids. Float
//! levels are still written as version 1, byte for byte as before, so files written
//! before version 2 existed decode unchanged; a file of any other version is refused
//! with a message naming the versions this build reads.
//!
//! # Layout of version 1 (little-endian throughout)
//!
//! ```text
//! magic        8 bytes  b"SNOWTEX1"
//! method       u8       0 isotropic, 1 basic, 2 improved
//! flags        u8       bit 0: coloured (the mesh is not all snow); other bits 0
//! n            u32      stored voxels per edge, halo included
//! halo         u32      0 or 1
//! level        u32      0 = finest
//! count        u32      voxels stored
//! cells        count x u32, strictly ascending linear indices `i + n (j + n k)`
//! payload      by method, one record per stored voxel in cell order (below)
//! ```
//!
//! A side is 5 f32: colour r g b, specular coefficient, Phong exponent. A `varint`
//! is an unsigned LEB128 number of at most 5 bytes.
//!
//! - Isotropic (the voxels with any non-zero value): density f32, normal tensor
//!   6 f32, colour sum 3 f32 when coloured.
//! - Basic: before the voxels, the orientation count `np` u32, the interpolation u8
//!   (0 normalised, 1 source) and the snow side. Per voxel: `np` f32 of the density
//!   sphere, the shading-point count (varint), and per point its index (u16 when
//!   `np <= 65536`, else u32; strictly ascending in a voxel), its area f32 and, when
//!   coloured, its side.
//! - Improved: before the voxels, the reduction (`max_entries` u32, `kept_fraction`,
//!   `c1`, `c2`, `c3` f32), the side table (count u32, sides) and each material's
//!   (front, back) side ids (count u32, 2 u32 each). Per voxel: the entry count
//!   (varint), per entry its normal 3 f32, area f32 and, when coloured, its two side
//!   ids (2 u32); then `S_a` f32 and, when coloured, `Kd_a` 3 f32.
//!
//! [`decode`] refuses anything else with a message: a wrong magic, a truncated or
//! over-long file, counts or indices out of range, non-finite numbers. It never
//! panics, and it allocates only what the bytes it holds can fill, except for the
//! isotropic method's dense grid, which takes what the header's resolution (at most
//! [`MAX_RESOLUTION`], as `texture.resolution`) needs.

use std::sync::Arc;

use super::aniso::{Side, SideTable};
use super::basic::{BasicLevel, ShadePoint, SphereDirs};
use super::improved::{Entry, ImprovedLevel};
use super::isotropic::IsoLevel;
use super::quant::{
    CompactIndex, Palette, Placement, QBasic, QImproved, QIso, QLevel, QStore, Scales,
};
use super::Texture;
use crate::config::{Interpolation, ReductionDesc, MAX_ORIENTATIONS};
use glam::Vec3;

/// The first 8 bytes of every encoded float texture (version 1).
pub const MAGIC: &[u8; 8] = b"SNOWTEX1";

/// The first 8 bytes of every encoded quantised texture (version 2).
pub const MAGIC_QUANTIZED: &[u8; 8] = b"SNOWTEX2";

/// Largest finest resolution a file may declare (`texture.resolution`'s limit).
pub const MAX_RESOLUTION: u32 = 512;

const ISOTROPIC: u8 = 0;
const BASIC: u8 = 1;
const IMPROVED: u8 = 2;
const COLOURED: u8 = 1;

/// Bytes of a side on file.
const SIDE_BYTES: usize = 20;

/// The level `t` as the bytes of a `.snowtex` file.
pub fn encode(t: &Texture) -> Vec<u8> {
    let mut w = Writer::default();
    match t {
        Texture::Isotropic(t) => encode_isotropic(&mut w, t),
        Texture::Basic(t) => encode_basic(&mut w, t),
        Texture::Improved(t) => encode_improved(&mut w, t),
        Texture::Quantized(t) => encode_quantized(&mut w, t),
    }
    w.out
}

/// The level held by `bytes` (what [`encode`] wrote), or why they are not one.
pub fn decode(bytes: &[u8]) -> Result<Texture, String> {
    let mut r = Reader { bytes, pos: 0 };
    let magic = r.take(MAGIC.len(), "the magic")?;
    let quantized = magic == MAGIC_QUANTIZED;
    if magic != MAGIC && !quantized {
        if magic.starts_with(b"SNOWTEX") {
            return Err(format!(
                "a snowfall texture of version {:?}; this build reads versions 1 (float, \"SNOWTEX1\") and 2 (quantised, \"SNOWTEX2\")",
                char::from(magic[7])
            ));
        }
        return Err(format!(
            "not a snowfall texture: the file starts with {magic:02x?}, expected \"SNOWTEX1\" or \"SNOWTEX2\""
        ));
    }
    let method = r.u8("the method")?;
    let flags = r.u8("the flags")?;
    if flags & !COLOURED != 0 {
        return Err(format!("unknown flags {flags:#04x} at byte 9"));
    }
    let coloured = flags & COLOURED != 0;
    let n = r.u32("the resolution")?;
    let halo = r.u32("the halo")?;
    let level = r.u32("the level")?;
    check_grid(n, halo, level)?;
    let texture = if quantized {
        let at = Placement { n, halo, level };
        Texture::Quantized(decode_quantized(&mut r, method, at, coloured)?)
    } else {
        match method {
            ISOTROPIC => Texture::Isotropic(decode_isotropic(&mut r, n, halo, level, coloured)?),
            BASIC => Texture::Basic(decode_basic(&mut r, n, halo, level, coloured)?),
            IMPROVED => Texture::Improved(decode_improved(&mut r, n, halo, level, coloured)?),
            m => {
                return Err(format!(
                    "unknown method {m} at byte 8; allowed: 0 (isotropic), 1 (basic), 2 (improved)"
                ))
            }
        }
    };
    if r.pos != bytes.len() {
        return Err(format!(
            "{} bytes after the end of the texture at byte {}",
            bytes.len() - r.pos,
            r.pos
        ));
    }
    Ok(texture)
}

/// The stored grid must be a power-of-two core of at most [`MAX_RESOLUTION`] voxels
/// (at the finest level) plus a halo of 0 or 1.
fn check_grid(n: u32, halo: u32, level: u32) -> Result<(), String> {
    if halo > 1 {
        return Err(format!("halo {halo}; allowed: 0 or 1"));
    }
    let core = n.saturating_sub(2 * halo);
    if core == 0 || !core.is_power_of_two() {
        return Err(format!(
            "resolution {n} with halo {halo}: the core is not a power of two"
        ));
    }
    if level >= 32 || (u64::from(core) << level) > u64::from(MAX_RESOLUTION) {
        return Err(format!(
            "resolution {core} at level {level}; allowed: a finest resolution of at most {MAX_RESOLUTION}"
        ));
    }
    Ok(())
}

fn header(w: &mut Writer, method: u8, coloured: bool, n: u32, halo: u32, level: u32) {
    w.out.extend_from_slice(MAGIC);
    header_fields(w, method, coloured, n, halo, level);
}

fn header_fields(w: &mut Writer, method: u8, coloured: bool, n: u32, halo: u32, level: u32) {
    w.u8(method);
    w.u8(if coloured { COLOURED } else { 0 });
    w.u32(n);
    w.u32(halo);
    w.u32(level);
}

fn cells_out(w: &mut Writer, cells: &[u32]) {
    w.u32(cells.len() as u32);
    for &c in cells {
        w.u32(c);
    }
}

/// The stored voxels' linear indices: strictly ascending, inside the `n^3` grid.
fn cells_in(r: &mut Reader, n: u32) -> Result<Vec<u32>, String> {
    let total = u64::from(n).pow(3);
    let count = r.count("the voxel count", 4)?;
    if count as u64 > total {
        return Err(format!(
            "{count} voxels stored in a grid of {total}; allowed: at most {total}"
        ));
    }
    let mut cells = Vec::with_capacity(count);
    for _ in 0..count {
        let c = r.u32("a voxel index")?;
        if u64::from(c) >= total {
            return Err(format!(
                "voxel index {c} outside the grid of {n}^3 (before byte {})",
                r.pos
            ));
        }
        if cells.last().is_some_and(|&last| c <= last) {
            return Err(format!(
                "voxel indices not strictly ascending ({c} after {}) before byte {}",
                cells.last().copied().unwrap_or(0),
                r.pos
            ));
        }
        cells.push(c);
    }
    Ok(cells)
}

fn encode_isotropic(w: &mut Writer, t: &IsoLevel) {
    let coloured = t.colour.is_some();
    header(w, ISOTROPIC, coloured, t.n, t.halo, t.level);
    let nonzero = |c: usize| {
        t.density[c].to_bits() != 0
            || t.tensor[c].iter().any(|x| x.to_bits() != 0)
            || t.colour
                .as_ref()
                .is_some_and(|col| col[c].iter().any(|x| x.to_bits() != 0))
    };
    let cells: Vec<u32> = (0..t.density.len())
        .filter(|&c| nonzero(c))
        .map(|c| c as u32)
        .collect();
    cells_out(w, &cells);
    for &c in &cells {
        let c = c as usize;
        w.f32(t.density[c]);
        for &x in &t.tensor[c] {
            w.f32(x);
        }
        if let Some(col) = &t.colour {
            for &x in &col[c] {
                w.f32(x);
            }
        }
    }
}

fn decode_isotropic(
    r: &mut Reader,
    n: u32,
    halo: u32,
    level: u32,
    coloured: bool,
) -> Result<IsoLevel, String> {
    let cells = cells_in(r, n)?;
    let per_voxel = 28 + if coloured { 12 } else { 0 };
    r.need(cells.len() * per_voxel, "the voxels' values")?;
    let total = (n as usize).pow(3);
    let mut density = vec![0.0f32; total];
    let mut tensor = vec![[0.0f32; 6]; total];
    let mut colour = coloured.then(|| vec![[0.0f32; 3]; total]);
    for &c in &cells {
        let c = c as usize;
        density[c] = r.f32("a density")?;
        for x in tensor[c].iter_mut() {
            *x = r.f32("a normal tensor")?;
        }
        if let Some(col) = colour.as_mut() {
            for x in col[c].iter_mut() {
                *x = r.f32("a colour")?;
            }
        }
    }
    Ok(IsoLevel::from_parts(
        n, halo, level, density, tensor, colour,
    ))
}

fn encode_basic(w: &mut Writer, t: &BasicLevel) {
    let coloured = t.shade_sides.is_some();
    header(w, BASIC, coloured, t.n, t.halo, t.level);
    let cells = t.index.cells();
    cells_out(w, &cells);
    let np = t.dirs.len();
    w.u32(np as u32);
    w.u8(match t.interpolation {
        Interpolation::Normalised => 0,
        Interpolation::Source => 1,
    });
    w.side(&t.snow);
    let wide = np > 1 << 16;
    for s in 0..cells.len() {
        for &d in t.sphere(s) {
            w.f32(d);
        }
        let range = t.start[s] as usize..t.start[s + 1] as usize;
        w.varint(range.len() as u32);
        for k in range {
            let e = &t.shade[k];
            if wide {
                w.u32(e.point);
            } else {
                w.u16(e.point as u16);
            }
            w.f32(e.area);
            if let Some(sides) = &t.shade_sides {
                w.side(&sides[k]);
            }
        }
    }
}

fn decode_basic(
    r: &mut Reader,
    n: u32,
    halo: u32,
    level: u32,
    coloured: bool,
) -> Result<BasicLevel, String> {
    let cells = cells_in(r, n)?;
    let (np, interpolation, snow) = read_basic_prelude(r)?;
    // Every voxel holds at least its sphere and a shading-point count.
    r.need(cells.len() * (np * 4 + 1), "the density spheres")?;
    let wide = np > 1 << 16;
    let point_bytes = if wide { 4 } else { 2 } + 4 + if coloured { SIDE_BYTES } else { 0 };
    let mut density = Vec::with_capacity(cells.len() * np);
    let mut start = Vec::with_capacity(cells.len() + 1);
    start.push(0u32);
    let mut shade = Vec::new();
    let mut shade_sides = coloured.then(Vec::new);
    for _ in 0..cells.len() {
        for _ in 0..np {
            density.push(r.f32("a density sphere")?);
        }
        let count = r.varint("a shading-point count")? as usize;
        if count > np {
            return Err(format!(
                "{count} shading points in a voxel of a {np}-point sphere (before byte {})",
                r.pos
            ));
        }
        r.need(count * point_bytes, "the shading points")?;
        let mut last: Option<u32> = None;
        for _ in 0..count {
            let point = if wide {
                r.u32("a shading point")?
            } else {
                u32::from(r.u16("a shading point")?)
            };
            if point as usize >= np || last.is_some_and(|l| point <= l) {
                return Err(format!(
                    "shading point {point} out of range or order (before byte {}); allowed: ascending below {np}",
                    r.pos
                ));
            }
            last = Some(point);
            let area = r.f32("a shading area")?;
            shade.push(ShadePoint { point, area });
            if let Some(ss) = shade_sides.as_mut() {
                ss.push(r.side()?);
            }
        }
        start.push(shade.len() as u32);
    }
    let dirs = Arc::new(SphereDirs::new(np));
    Ok(BasicLevel::from_parts(
        n,
        halo,
        level,
        dirs,
        interpolation,
        &cells,
        density,
        start,
        shade,
        shade_sides,
        snow,
    ))
}

fn encode_improved(w: &mut Writer, t: &ImprovedLevel) {
    let coloured = t.entry_sides.is_some();
    header(w, IMPROVED, coloured, t.n, t.halo, t.level);
    let cells = t.index.cells();
    cells_out(w, &cells);
    let red = &t.reduction;
    w.u32(red.max_entries_at(0));
    for x in [red.kept_fraction, red.c1, red.c2, red.c3] {
        w.f32(x);
    }
    w.u32(t.sides.sides.len() as u32);
    for s in &t.sides.sides {
        w.side(s);
    }
    w.u32(t.sides.of_material.len() as u32);
    for &(f, b) in &t.sides.of_material {
        w.u32(f);
        w.u32(b);
    }
    for s in 0..cells.len() {
        let range = t.start[s] as usize..t.start[s + 1] as usize;
        w.varint(range.len() as u32);
        for k in range {
            let e = &t.entries[k];
            for x in e.normal.to_array() {
                w.f32(x);
            }
            w.f32(e.area);
            if let Some(es) = &t.entry_sides {
                w.u32(es[k][0]);
                w.u32(es[k][1]);
            }
        }
        w.f32(t.lump_area[s]);
        if coloured {
            let c = t.lump_colour.as_ref().map_or([1.0; 3], |c| c[s]);
            for x in c {
                w.f32(x);
            }
        }
    }
}

fn decode_improved(
    r: &mut Reader,
    n: u32,
    halo: u32,
    level: u32,
    coloured: bool,
) -> Result<ImprovedLevel, String> {
    let cells = cells_in(r, n)?;
    let (reduction, sides) = read_reduction(r, coloured)?;
    let side_count = sides.sides.len();
    // Every voxel holds at least an entry count and `S_a`.
    r.need(cells.len() * 5, "the voxels")?;
    let entry_bytes = 16 + if coloured { 4 } else { 0 };
    let mut start = Vec::with_capacity(cells.len() + 1);
    start.push(0u32);
    let mut entries = Vec::new();
    let mut entry_sides = coloured.then(Vec::new);
    let mut lump_area = Vec::with_capacity(cells.len());
    let mut lump_colour = coloured.then(|| Vec::with_capacity(cells.len()));
    for _ in 0..cells.len() {
        let count = r.varint("an entry count")? as usize;
        r.need(count * entry_bytes, "the entries")?;
        for _ in 0..count {
            let normal = Vec3::new(r.f32("a normal")?, r.f32("a normal")?, r.f32("a normal")?);
            let area = r.f32("an entry area")?;
            entries.push(Entry { normal, area });
            if let Some(es) = entry_sides.as_mut() {
                let pair = [r.u32("a side id")?, r.u32("a side id")?];
                if pair.iter().any(|&id| id as usize >= side_count) {
                    return Err(format!(
                        "entry sides {pair:?} of {side_count} (before byte {})",
                        r.pos
                    ));
                }
                es.push(pair);
            }
        }
        start.push(entries.len() as u32);
        lump_area.push(r.f32("a lumped area")?);
        if let Some(lc) = lump_colour.as_mut() {
            lc.push([
                r.f32("a lumped colour")?,
                r.f32("a lumped colour")?,
                r.f32("a lumped colour")?,
            ]);
        }
    }
    Ok(ImprovedLevel::from_parts(
        n,
        halo,
        level,
        &cells,
        start,
        entries,
        entry_sides,
        lump_area,
        lump_colour,
        sides,
        reduction,
    ))
}

fn write_reduction(w: &mut Writer, red: &ReductionDesc, sides: &SideTable) {
    w.u32(red.max_entries_at(0));
    for x in [red.kept_fraction, red.c1, red.c2, red.c3] {
        w.f32(x);
    }
    w.u32(sides.sides.len() as u32);
    for s in &sides.sides {
        w.side(s);
    }
    w.u32(sides.of_material.len() as u32);
    for &(f, b) in &sides.of_material {
        w.u32(f);
        w.u32(b);
    }
}

/// The basic type's prelude, in both file versions: its orientation count (checked),
/// density interpolation and snow side.
fn read_basic_prelude(r: &mut Reader) -> Result<(usize, Interpolation, Side), String> {
    let np = r.u32("the orientation count")? as usize;
    if !(1..=MAX_ORIENTATIONS as usize).contains(&np) {
        return Err(format!(
            "{np} orientations; allowed: 1 to {MAX_ORIENTATIONS}"
        ));
    }
    let interpolation = match r.u8("the interpolation")? {
        0 => Interpolation::Normalised,
        1 => Interpolation::Source,
        i => {
            return Err(format!(
                "unknown interpolation {i}; allowed: 0 (normalised), 1 (source)"
            ))
        }
    };
    Ok((np, interpolation, r.side()?))
}

/// The improved type's prelude, in both file versions: its reduction (`max_entries`,
/// `kept_fraction`, `c1`, `c2`, `c3`), its sides and each material's front and back side.
fn read_reduction(r: &mut Reader, coloured: bool) -> Result<(ReductionDesc, SideTable), String> {
    let max_entries = r.u32("the reduction")?;
    let mut c = [0.0f32; 4];
    for x in c.iter_mut() {
        *x = r.f32("the reduction")?;
    }
    let reduction = ReductionDesc {
        max_entries: vec![max_entries],
        kept_fraction: c[0],
        c1: c[1],
        c2: c[2],
        c3: c[3],
    };
    let side_count = r.count("the side count", SIDE_BYTES)?;
    if !(1..=1 << 24).contains(&side_count) {
        return Err(format!("{side_count} sides; allowed: 1 to 16777216"));
    }
    let mut sides = Vec::with_capacity(side_count);
    for _ in 0..side_count {
        sides.push(r.side()?);
    }
    let material_count = r.count("the material count", 8)?;
    if material_count == 0 {
        return Err("no material; allowed: at least 1".to_string());
    }
    let mut of_material = Vec::with_capacity(material_count);
    let side_id = |r: &mut Reader, what: &str| -> Result<u32, String> {
        let id = r.u32(what)?;
        if id as usize >= side_count {
            return Err(format!("side {id} of {side_count} (before byte {})", r.pos));
        }
        Ok(id)
    };
    for _ in 0..material_count {
        of_material.push((side_id(r, "a front side")?, side_id(r, "a back side")?));
    }
    let sides = SideTable {
        sides,
        of_material,
        of_polygon: Vec::new(),
        coloured,
    };
    Ok((reduction, sides))
}

/// A quantised level (version 2): the header's fields, the method's prelude (basic:
/// `np` u32, interpolation u8, snow side; improved: the reduction and side table
/// as version 1 writes them), the bricks (count u32, then per brick its position
/// u32, strictly ascending, and its occupancy mask u64), the scales (`top` f32,
/// `step` f32, one u8 per occupied voxel in brick order), the palette (count u32,
/// per code its length varint and bytes) and per voxel its code id (u8 up to 256
/// codes, u16 up to 65,536, else u32).
fn encode_quantized(w: &mut Writer, t: &QLevel) {
    let at = t.placement();
    let (method, coloured) = match t {
        QLevel::Isotropic(q) => (ISOTROPIC, q.coloured()),
        QLevel::Basic(q) => (BASIC, q.coloured()),
        QLevel::Improved(q) => (IMPROVED, q.coloured()),
    };
    w.out.extend_from_slice(MAGIC_QUANTIZED);
    header_fields(w, method, coloured, at.n, at.halo, at.level);
    match t {
        QLevel::Isotropic(_) => {}
        QLevel::Basic(q) => {
            w.u32(q.dirs.len() as u32);
            w.u8(match q.interpolation {
                Interpolation::Normalised => 0,
                Interpolation::Source => 1,
            });
            w.side(&q.snow());
        }
        QLevel::Improved(q) => write_reduction(w, &q.reduction, &q.sides),
    }
    let store = t.store();
    let bricks = store.index.stored_bricks();
    w.u32(bricks.len() as u32);
    for (p, m) in &bricks {
        w.u32(*p);
        w.out.extend_from_slice(&m.to_le_bytes());
    }
    let (top, step, codes) = store.scales().parts();
    w.f32(top);
    w.f32(step);
    w.out.extend_from_slice(codes);
    let palette = store.palette();
    w.u32(palette.len() as u32);
    for c in 0..palette.len() {
        let code = palette.distinct(c);
        w.varint(code.len() as u32);
        w.out.extend_from_slice(code);
    }
    let count = palette.len();
    for id in palette.ids() {
        if count <= 1 << 8 {
            w.u8(id as u8);
        } else if count <= 1 << 16 {
            w.u16(id as u16);
        } else {
            w.u32(id);
        }
    }
}

fn decode_quantized(
    r: &mut Reader,
    method: u8,
    at: Placement,
    coloured: bool,
) -> Result<QLevel, String> {
    enum Prelude {
        Iso,
        Basic(Arc<SphereDirs>, Interpolation, Side),
        Improved(ReductionDesc, SideTable),
    }
    let prelude = match method {
        ISOTROPIC => Prelude::Iso,
        BASIC => {
            let (np, interpolation, snow) = read_basic_prelude(r)?;
            Prelude::Basic(Arc::new(SphereDirs::new(np)), interpolation, snow)
        }
        IMPROVED => {
            let (reduction, sides) = read_reduction(r, coloured)?;
            Prelude::Improved(reduction, sides)
        }
        m => {
            return Err(format!(
                "unknown method {m} at byte 8; allowed: 0 (isotropic), 1 (basic), 2 (improved)"
            ))
        }
    };
    let bpe = at.n.div_ceil(4);
    let positions_total = u64::from(bpe).pow(3);
    let brick_count = r.count("the brick count", 12)?;
    if brick_count as u64 > positions_total {
        return Err(format!(
            "{brick_count} bricks in a grid of {positions_total}; allowed: at most {positions_total}"
        ));
    }
    let mut positions = Vec::with_capacity(brick_count);
    let mut masks = Vec::with_capacity(brick_count);
    let mut slots = 0usize;
    for _ in 0..brick_count {
        let p = r.u32("a brick position")?;
        if u64::from(p) >= positions_total || positions.last().is_some_and(|&l| p <= l) {
            return Err(format!(
                "brick position {p} out of range or order (before byte {}); allowed: ascending below {positions_total}",
                r.pos
            ));
        }
        let m = u64::from_le_bytes(r.array("a brick mask")?);
        // Voxels of a brick outside the grid (when n is not a multiple of 4).
        let (bx, by, bz) = (p % bpe, (p / bpe) % bpe, p / (bpe * bpe));
        let inside = (0..64u32).all(|l| {
            m & (1 << l) == 0 || {
                let (i, j, k) = (bx * 4 + l % 4, by * 4 + (l / 4) % 4, bz * 4 + l / 16);
                i < at.n && j < at.n && k < at.n
            }
        });
        if m == 0 || !inside {
            return Err(format!(
                "brick mask {m:#018x} at position {p} is empty or reaches outside the grid of {}^3 (before byte {})",
                at.n, r.pos
            ));
        }
        slots += m.count_ones() as usize;
        positions.push(p);
        masks.push(m);
    }
    let top = r.f32("the scale ramp")?;
    let step = r.f32("the scale ramp")?;
    if !(top.abs() <= 64.0 && (0.0..=1.0).contains(&step)) {
        return Err(format!(
            "scale ramp top {top}, step {step}; allowed: a top within 64 octaves of 1 and a step from 0 to 1"
        ));
    }
    let codes = r.take(slots, "the scales")?.to_vec();
    let count = r.count("the palette size", 1)?;
    let mut palette = Vec::with_capacity(count);
    for _ in 0..count {
        let len = r.varint("a code length")? as usize;
        let code = r.take(len, "a code")?.to_vec();
        let checked = match &prelude {
            Prelude::Iso => {
                let want = QIso::code_len(coloured);
                if code.len() != want {
                    Err(format!("a code of {} bytes; allowed: {want}", code.len()))
                } else if coloured
                    && (8..20).step_by(4).any(|i| {
                        !f32::from_le_bytes([code[i], code[i + 1], code[i + 2], code[i + 3]])
                            .is_finite()
                    })
                {
                    Err("a colour that is not finite".to_string())
                } else {
                    Ok(())
                }
            }
            Prelude::Basic(dirs, _, _) => QBasic::check_code(&code, dirs.len(), coloured),
            Prelude::Improved(_, sides) => {
                QImproved::check_code(&code, sides.sides.len(), coloured)
            }
        };
        checked.map_err(|e| format!("{e} (before byte {})", r.pos))?;
        palette.push(code);
    }
    let mut ids = Vec::with_capacity(slots);
    for _ in 0..slots {
        let id = if count <= 1 << 8 {
            u32::from(r.u8("a code id")?)
        } else if count <= 1 << 16 {
            u32::from(r.u16("a code id")?)
        } else {
            r.u32("a code id")?
        };
        if id as usize >= count {
            return Err(format!("code id {id} of {count} (before byte {})", r.pos));
        }
        ids.push(id);
    }
    let index = CompactIndex::from_bricks(at.n, &positions, &masks);
    let store = QStore::from_parts(
        index,
        Scales::from_parts(top, step, codes),
        Palette::from_parts(&palette, ids),
    );
    Ok(match prelude {
        Prelude::Iso => QLevel::Isotropic(QIso::from_store(at, store, coloured)),
        Prelude::Basic(dirs, interpolation, snow) => QLevel::Basic(QBasic::from_store(
            at,
            dirs,
            interpolation,
            store,
            coloured,
            snow,
        )),
        Prelude::Improved(reduction, sides) => {
            QLevel::Improved(QImproved::from_store(at, store, sides, reduction, coloured))
        }
    })
}

#[derive(Default)]
struct Writer {
    out: Vec<u8>,
}

impl Writer {
    fn u8(&mut self, x: u8) {
        self.out.push(x);
    }

    fn u16(&mut self, x: u16) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }

    fn u32(&mut self, x: u32) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }

    fn f32(&mut self, x: f32) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }

    fn varint(&mut self, mut x: u32) {
        while x >= 0x80 {
            self.out.push((x as u8 & 0x7f) | 0x80);
            x >>= 7;
        }
        self.out.push(x as u8);
    }

    fn side(&mut self, s: &Side) {
        for x in s.colour.to_array() {
            self.f32(x);
        }
        self.f32(s.specular);
        self.f32(s.phong);
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn truncated(&self, len: usize, what: &str) -> String {
        format!(
            "truncated: {what} needs {len} bytes at byte {}, the file has {} left",
            self.pos,
            self.remaining()
        )
    }

    /// An error unless at least `len` bytes are left (checked before allocating).
    fn need(&self, len: usize, what: &str) -> Result<(), String> {
        if len > self.remaining() {
            return Err(self.truncated(len, what));
        }
        Ok(())
    }

    fn take(&mut self, len: usize, what: &str) -> Result<&'a [u8], String> {
        self.need(len, what)?;
        let s = &self.bytes[self.pos..self.pos + len];
        self.pos += len;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }

    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.array::<1>(what)?[0])
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    /// A finite f32.
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        let x = f32::from_le_bytes(self.array(what)?);
        if !x.is_finite() {
            return Err(format!(
                "{what} is not finite ({x}) at byte {}",
                self.pos - 4
            ));
        }
        Ok(x)
    }

    /// A u32 count of items that take at least `item_bytes` each: an error if the
    /// rest of the file cannot hold them.
    fn count(&mut self, what: &str, item_bytes: usize) -> Result<usize, String> {
        let count = self.u32(what)? as usize;
        self.need(count.saturating_mul(item_bytes), what)?;
        Ok(count)
    }

    fn varint(&mut self, what: &str) -> Result<u32, String> {
        let mut x = 0u32;
        for i in 0..5 {
            let b = self.u8(what)?;
            if i == 4 && b > 0x0f {
                return Err(format!("{what} overflows 32 bits at byte {}", self.pos - 1));
            }
            x |= u32::from(b & 0x7f) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(x);
            }
        }
        Err(format!("{what} overflows 32 bits at byte {}", self.pos - 1))
    }

    fn side(&mut self) -> Result<Side, String> {
        let colour = Vec3::new(
            self.f32("a side's colour")?,
            self.f32("a side's colour")?,
            self.f32("a side's colour")?,
        );
        Ok(Side {
            colour,
            specular: self.f32("a side's specular")?,
            phong: self.f32("a side's Phong exponent")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::TextureCache;
    use crate::config::{CrystalKind, Method, SceneDesc};
    use crate::flake::Prototype;
    use rand::{Rng, SeedableRng};
    use std::path::Path;

    fn desc(extra: &str) -> SceneDesc {
        let text = format!("[snow]\nprototypes = 1\n[texture]\nresolution = 16\n{extra}");
        crate::config::parse(&text, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A generated snow crystal (not coloured) and the helix (coloured).
    fn prototypes(desc: &SceneDesc) -> Arc<Vec<Prototype>> {
        let mut protos = crate::flake::generate_prototypes(&desc.snow, desc.seed);
        let (mesh, materials) = crate::flake::helix::helix(8.0);
        protos.push(Prototype {
            kind: CrystalKind::Mesh,
            size_mm: 2.0 * mesh.radius(),
            mesh,
            materials,
        });
        Arc::new(protos)
    }

    /// Every level of every prototype for `method`.
    fn levels(desc: &SceneDesc, method: Method) -> Vec<Arc<Texture>> {
        let protos = prototypes(desc);
        let mut texture = desc.texture.clone();
        texture.method = method;
        let cache = TextureCache::new(protos.clone(), &texture, &desc.shading);
        let levels = cache.frame(0).levels();
        let keys: Vec<(u32, u32)> = (0..protos.len() as u32)
            .flat_map(|p| (0..levels).map(move |l| (p, l)))
            .collect();
        cache.ensure(&keys);
        keys.iter().map(|&(p, l)| cache.get(p, l)).collect()
    }

    fn random_dir(r: &mut impl Rng) -> Vec3 {
        loop {
            let v = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }

    /// `a` and `b` answer every query with the same bits.
    fn assert_same(a: &Texture, b: &Texture, desc: &SceneDesc) {
        assert_eq!(a.method(), b.method());
        assert_eq!(a.resolution(), b.resolution());
        assert_eq!(a.halo(), b.halo());
        assert_eq!(a.level(), b.level());
        assert_eq!(a.bytes(), b.bytes());
        assert_eq!(a.orientations(), b.orientations());
        assert_eq!(a.occupied_voxels(), b.occupied_voxels());
        assert_eq!(a.peak_density().to_bits(), b.peak_density().to_bits());
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(u64::from(a.level()) + 7);
        let n = a.resolution() as f32;
        let (mut wa, mut wb, mut hits) = (Vec::new(), Vec::new(), 0);
        for _ in 0..3000 {
            let g = Vec3::new(
                r.random_range(0.0..n),
                r.random_range(0.0..n),
                r.random_range(0.0..n),
            );
            let (eye, light) = (random_dir(&mut r), random_dir(&mut r));
            a.facing(eye, &mut wa);
            b.facing(eye, &mut wb);
            assert_eq!(wa, wb);
            assert_eq!(a.maybe_occupied(g), b.maybe_occupied(g));
            let (da, db) = (a.density(g, eye, &wa), b.density(g, eye, &wb));
            assert_eq!(da.to_bits(), db.to_bits(), "density at {g}");
            let la = a.lookup(g, eye, &wa, light, &desc.shading);
            let lb = b.lookup(g, eye, &wb, light, &desc.shading);
            assert_eq!(la.density().to_bits(), lb.density().to_bits());
            let sa = a.shade(&la, light, eye, 0.8, 0.3, &desc.shading);
            let sb = b.shade(&lb, light, eye, 0.8, 0.3, &desc.shading);
            assert_eq!(
                sa.to_array().map(f32::to_bits),
                sb.to_array().map(f32::to_bits)
            );
            hits += usize::from(da > 0.0);
        }
        if a.occupied_voxels() > 20 {
            assert!(hits > 0, "the random lookups met no geometry");
        }
    }

    fn round_trip(desc: &SceneDesc, method: Method) -> Vec<Vec<u8>> {
        let mut files = Vec::new();
        for t in levels(desc, method) {
            let bytes = encode(&t);
            let back = decode(&bytes).unwrap_or_else(|e| panic!("{method:?}: {e}"));
            assert_same(&t, &back, desc);
            assert_eq!(encode(&back), bytes, "re-encoding gives the same bytes");
            files.push(bytes);
        }
        files
    }

    #[test]
    fn every_method_round_trips_to_the_same_lookups() {
        let d = desc("orientations = [24, 12, 6]");
        for method in [Method::Isotropic, Method::Basic, Method::Improved] {
            let files = round_trip(&d, method);
            assert!(files.iter().all(|f| f.starts_with(MAGIC)));
        }
        // The source interpolation (a different peak) and a reduction that lumps.
        let d = desc("orientations = 7\ninterpolation = \"source\"\n[reduction]\nmax_entries = 2\nkept_fraction = 0.7");
        round_trip(&d, Method::Basic);
        round_trip(&d, Method::Improved);
    }

    #[test]
    fn the_file_is_smaller_than_the_level_in_memory() {
        let d = desc("orientations = 24");
        for method in [Method::Isotropic, Method::Basic, Method::Improved] {
            for t in levels(&d, method) {
                if t.occupied_voxels() > 8 {
                    assert!(
                        encode(&t).len() < t.bytes(),
                        "{method:?} level {}",
                        t.level()
                    );
                }
            }
        }
    }

    #[test]
    fn truncated_extended_or_garbage_input_is_refused_without_panicking() {
        let d = desc("orientations = 6");
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for method in [Method::Isotropic, Method::Basic, Method::Improved] {
            for bytes in round_trip(&d, method).into_iter().step_by(2) {
                let mut cuts: Vec<usize> = (0..bytes.len().min(80)).collect();
                cuts.extend((0..200).map(|_| r.random_range(0..bytes.len())));
                for cut in cuts {
                    assert!(decode(&bytes[..cut]).is_err(), "{method:?} cut at {cut}");
                }
                let mut longer = bytes.clone();
                longer.push(0);
                assert!(decode(&longer).is_err());
                // Flipped bytes: refused or decoded, never a panic.
                for _ in 0..300 {
                    let mut bad = bytes.clone();
                    let i = r.random_range(0..bad.len());
                    bad[i] ^= 1 << r.random_range(0..8);
                    let _ = decode(&bad);
                    let i = r.random_range(MAGIC.len()..bad.len());
                    bad[i] = r.random();
                    let _ = decode(&bad);
                }
            }
        }
        for len in [0, 1, 7, 8, 20, 100, 5000] {
            for _ in 0..50 {
                let garbage: Vec<u8> = (0..len).map(|_| r.random()).collect();
                assert!(decode(&garbage).is_err());
                // A valid header followed by garbage.
                for method in [ISOTROPIC, BASIC, IMPROVED] {
                    let mut w = Writer::default();
                    header(&mut w, method, r.random(), 18, 1, 0);
                    w.out.extend_from_slice(&garbage);
                    let _ = decode(&w.out);
                }
            }
        }
        let mut w = Writer::default();
        header(&mut w, ISOTROPIC, false, 1 << 20, 0, 0);
        let e = decode(&w.out).unwrap_err();
        assert!(e.contains("at most 512"), "{e}");
    }
}
