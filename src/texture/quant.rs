//! Quantised storage of the three texture methods (`[texture] storage =
//! "quantized"`, docs/method.md §17): the same lookups as the float levels, from
//! fewer bytes.
//!
//! Every method stores the same three parts:
//! - a compact brick index ([`CompactIndex`]): only the occupied 4^3 bricks, each an
//!   occupancy mask (64 bits) and its first slot (u16, or u32 past 65,535 voxels),
//!   found through a bit per brick position and a running count per 64 of them;
//! - per occupied voxel a scale `s` in 8 bits on the level's logarithmic ramp
//!   ([`Scales`]): within 1.4 % of its value, or 0 below [`SCALE_OCTAVES`] octaves
//!   under the level's largest;
//! - per occupied voxel the id of its code in the level's palette: the voxel's values
//!   divided by its exact scale (so every value is in `[0, 1]`), each in 8 bits (an
//!   absolute error of at most `1 / 510` of `s`), normals octahedral in two bytes
//!   (within [`OCT_ERROR`] rad), colours, sides and side ids exact. Voxels whose
//!   polygons are alike (the same plane through many voxels, the common case for
//!   snow crystals) share one code, so a level stores each distinct code once and
//!   per voxel one byte (up to 256 codes), two (up to 65,536) or four.
//!
//! The codes, by method:
//! - isotropic: density, area (the tensor's trace), the tensor divided by its trace
//!   (`xx, yy, zz` in `[0, 1]`, `xy, xz, yz` in `[-1/2, 1/2]`), and when coloured the
//!   mean colour (3 f32); the scale is the larger of density and area;
//! - basic: the density sphere (`np` bytes), the shading-point count (u16), per point
//!   its index (u16) and area (and when coloured its side, 5 f32); the scale is the
//!   largest sphere value or point area;
//! - improved: the entry count (u16), per entry its normal and area (and when
//!   coloured its two side ids, 2 u32), `S_a`, and when coloured `Kd_a` (3 f32); the
//!   scale is the largest entry area or `S_a`.
//!
//! A quantised level answers a lookup with the float level's arithmetic on the
//! decoded values, so its error is the values' error above carried through
//! trilinear interpolation and (17) or (20); tests/quantized.rs bounds it against
//! the float levels over many random points and directions. The empty-space test
//! ([`CompactIndex::maybe_occupied`]) works by bricks, so it says "maybe" in a few
//! more empty cells than the float levels' test; a lookup there finds nothing.

use std::collections::HashMap;
use std::sync::Arc;

use glam::{Vec2, Vec3};

use super::aniso::{add_side, AnisoSample, Side, SideTable};
use super::basic::{BasicLevel, SphereDirs};
use super::improved::ImprovedLevel;
use super::isotropic::{IsoLevel, IsoSample};
use super::sparse::{Corners, EMPTY};
use crate::config::{Interpolation, Method, ReductionDesc, ShadingDesc};

/// Voxels per brick edge.
const BRICK: u32 = 4;

/// Largest value of an 8-bit unit code.
const UNIT: f32 = 255.0;

/// Octaves of scale below the level's largest that a voxel's scale code covers;
/// smaller scales are stored as zero.
pub const SCALE_OCTAVES: f32 = 10.0;

/// The voxels' scales of one level, 8 bits each on a logarithmic ramp: code 0 is
/// zero and code `c >= 1` is `2^(top - (255 - c) step)`, `top` the log2 of the
/// level's largest scale and `step = min(range, SCALE_OCTAVES) / 254` octaves, so a
/// scale comes back within a factor `2^(step / 2)` (at most 1.4 %) of its value.
#[derive(Debug, Clone)]
pub struct Scales {
    top: f32,
    step: f32,
    codes: Vec<u8>,
}

impl Scales {
    /// The codes of `values` (each `>= 0`).
    pub fn new(values: &[f32]) -> Scales {
        let logs = values
            .iter()
            .filter(|&&x| x > 0.0 && x.is_finite())
            .map(|x| x.log2());
        let (lo, hi) = logs.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), l| {
            (a.min(l), b.max(l))
        });
        if hi == f32::NEG_INFINITY {
            return Scales {
                top: 0.0,
                step: 0.0,
                codes: vec![0; values.len()],
            };
        }
        let step = (hi - lo).min(SCALE_OCTAVES) / 254.0;
        let codes = values
            .iter()
            .map(|&x| {
                if !(x > 0.0 && x.is_finite()) {
                    return 0;
                }
                if step == 0.0 {
                    return 255;
                }
                let c = 255.0 - ((hi - x.log2()) / step).round();
                if c < 1.0 {
                    0
                } else {
                    c.min(255.0) as u8
                }
            })
            .collect();
        Scales {
            top: hi,
            step,
            codes,
        }
    }

    /// Scales from their stored parts (see [`Scales::parts`]).
    pub fn from_parts(top: f32, step: f32, codes: Vec<u8>) -> Scales {
        Scales { top, step, codes }
    }

    /// `(top, step, codes)`.
    pub fn parts(&self) -> (f32, f32, &[u8]) {
        (self.top, self.step, &self.codes)
    }

    /// The largest relative error of a non-zero scale: `2^(step / 2) - 1`.
    pub fn relative_error(&self) -> f32 {
        (0.5 * self.step).exp2() - 1.0
    }

    /// Scale of slot `s`.
    #[inline]
    pub fn get(&self, s: usize) -> f32 {
        self.value(self.codes[s])
    }

    #[inline]
    fn value(&self, c: u8) -> f32 {
        if c == 0 {
            0.0
        } else {
            (self.top - f32::from(255 - c) * self.step).exp2()
        }
    }

    fn bytes(&self) -> usize {
        8 + self.codes.len()
    }
}

/// `x` in `[0, 1]` as an 8-bit unit code.
fn unorm(x: f32) -> u8 {
    (x.clamp(0.0, 1.0) * UNIT).round() as u8
}

#[inline]
fn unorm_value(q: u8) -> f32 {
    f32::from(q) * (1.0 / UNIT)
}

/// `x` in `[-1/2, 1/2]` as an 8-bit code.
fn half_snorm(x: f32) -> u8 {
    ((x.clamp(-0.5, 0.5) + 0.5) * UNIT).round() as u8
}

#[inline]
fn half_snorm_value(q: u8) -> f32 {
    f32::from(q) * (1.0 / UNIT) - 0.5
}

fn push_f32(out: &mut Vec<u8>, x: f32) {
    out.extend_from_slice(&x.to_le_bytes());
}

#[inline]
fn f32_at(w: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([w[i], w[i + 1], w[i + 2], w[i + 3]])
}

fn push_u32(out: &mut Vec<u8>, x: u32) {
    out.extend_from_slice(&x.to_le_bytes());
}

#[inline]
fn u32_at(w: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([w[i], w[i + 1], w[i + 2], w[i + 3]])
}

fn push_u16(out: &mut Vec<u8>, x: u16) {
    out.extend_from_slice(&x.to_le_bytes());
}

#[inline]
fn u16_at(w: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([w[i], w[i + 1]])
}

/// Unit vector `n` as two bytes: the octahedral map (the sphere folded onto the
/// square `|x| + |y| <= 1`, the lower half unfolded into the corners), each
/// coordinate to the nearest of 255 values over `[-1, 1]`. A decoded normal is
/// within [`OCT_ERROR`] rad of `n`.
pub fn oct_encode(n: Vec3) -> [u8; 2] {
    let n = n / (n.x.abs() + n.y.abs() + n.z.abs()).max(f32::MIN_POSITIVE);
    let p = if n.z >= 0.0 {
        Vec2::new(n.x, n.y)
    } else {
        let s = |v: f32| if v >= 0.0 { 1.0 } else { -1.0 };
        Vec2::new((1.0 - n.y.abs()) * s(n.x), (1.0 - n.x.abs()) * s(n.y))
    };
    let q = |v: f32| ((v.clamp(-1.0, 1.0) * 0.5 + 0.5) * OCT_STEPS).round() as u8;
    [q(p.x), q(p.y)]
}

/// Steps of an octahedral coordinate over `[-1, 1]`: an even count, so that 0 (and
/// so every axis) is exact.
const OCT_STEPS: f32 = 254.0;

/// The largest angle (rad) between a unit vector and its [`oct_encode`] code
/// decoded (measured over 100,000 random directions: 0.0165).
pub const OCT_ERROR: f32 = 0.02;

/// The unit normal of an [`oct_encode`] code.
#[inline]
pub fn oct_decode(c: [u8; 2]) -> Vec3 {
    let x = (f32::from(c[0]) * (2.0 / OCT_STEPS) - 1.0).min(1.0);
    let y = (f32::from(c[1]) * (2.0 / OCT_STEPS) - 1.0).min(1.0);
    let z = 1.0 - x.abs() - y.abs();
    let t = (-z).max(0.0);
    let x = x + if x >= 0.0 { -t } else { t };
    let y = y + if y >= 0.0 { -t } else { t };
    Vec3::new(x, y, z).normalize_or(Vec3::Z)
}

/// Where each occupied voxel's data sits, from only the occupied bricks.
#[derive(Debug, Clone)]
pub struct CompactIndex {
    n: u32,
    bricks_per_edge: u32,
    /// Bit per brick position: the brick holds an occupied voxel.
    top: Vec<u64>,
    /// Stored bricks before each word of `top`.
    rank: Vec<u32>,
    /// Bit per brick position: it or one of its 26 neighbours is stored, so a
    /// trilinear lookup in it may see an occupied voxel.
    near: Vec<u64>,
    /// Occupied voxels of each stored brick (x fastest within the brick).
    mask: Vec<u64>,
    /// Slots before each stored brick.
    base: Indices,
    slots: usize,
}

impl CompactIndex {
    /// The index of a grid of `n^3` voxels whose occupied voxels are `cells` (linear
    /// indices, strictly ascending), and for each of its slots the position in
    /// `cells` of the voxel it holds (slots follow bricks, not linear indices).
    pub fn new(n: u32, cells: &[u32]) -> (CompactIndex, Vec<u32>) {
        let bpe = n.div_ceil(BRICK);
        let split = |c: u32| {
            let (i, j, k) = (c % n, (c / n) % n, c / (n * n));
            let b = (i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK));
            let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
            (b, local)
        };
        let mut by_brick: Vec<(u32, u32, u32)> = cells
            .iter()
            .enumerate()
            .map(|(s, &c)| {
                let (b, l) = split(c);
                (b, l, s as u32)
            })
            .collect();
        by_brick.sort_unstable();
        let mut mask: Vec<u64> = Vec::new();
        let mut order = Vec::with_capacity(cells.len());
        let mut last = u32::MAX;
        for &(b, l, s) in &by_brick {
            if b != last {
                mask.push(0);
                last = b;
            }
            *mask.last_mut().expect("pushed") |= 1 << l;
            order.push(s);
        }
        let positions_list: Vec<u32> = by_brick
            .iter()
            .map(|x| x.0)
            .collect::<Vec<_>>()
            .chunk_by(|a, b| a == b)
            .map(|c| c[0])
            .collect();
        let index = CompactIndex::from_bricks(n, &positions_list, &mask);
        (index, order)
    }

    /// The index of a grid of `n^3` voxels from its stored bricks: their positions
    /// (strictly ascending, below `ceil(n / 4)^3`) and occupancy masks (non-zero).
    pub fn from_bricks(n: u32, positions: &[u32], masks: &[u64]) -> CompactIndex {
        let bpe = n.div_ceil(BRICK);
        let total = (bpe as usize).pow(3);
        let words = total.div_ceil(64);
        let mut top = vec![0u64; words];
        for &b in positions {
            top[b as usize / 64] |= 1 << (b % 64);
        }
        let mut base = Vec::with_capacity(masks.len());
        let mut slots = 0u32;
        for m in masks {
            base.push(slots);
            slots += m.count_ones();
        }
        let mut rank = Vec::with_capacity(words);
        let mut count = 0u32;
        for w in &top {
            rank.push(count);
            count += w.count_ones();
        }
        let mut near = vec![0u64; words];
        let b = bpe as i64;
        for p in 0..total as i64 {
            if top[p as usize / 64] & (1 << (p % 64)) == 0 {
                continue;
            }
            let (x, y, z) = (p % b, (p / b) % b, p / (b * b));
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (u, v, w) = (x + dx, y + dy, z + dz);
                        if u >= 0 && v >= 0 && w >= 0 && u < b && v < b && w < b {
                            let q = (u + b * (v + b * w)) as usize;
                            near[q / 64] |= 1 << (q % 64);
                        }
                    }
                }
            }
        }
        CompactIndex {
            n,
            bricks_per_edge: bpe,
            top,
            rank,
            near,
            mask: masks.to_vec(),
            base: Indices::new(base, slots as usize + 1),
            slots: slots as usize,
        }
    }

    /// The stored bricks: (position, occupancy mask), ascending.
    pub fn stored_bricks(&self) -> Vec<(u32, u64)> {
        let mut out = Vec::with_capacity(self.mask.len());
        for (w, &word) in self.top.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let b = bits.trailing_zeros();
                bits &= bits - 1;
                out.push((w as u32 * 64 + b, self.mask[out.len()]));
            }
        }
        out
    }

    /// Stored voxels per edge.
    pub fn n(&self) -> u32 {
        self.n
    }

    /// Occupied voxels.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Stored bricks.
    pub fn bricks(&self) -> usize {
        self.mask.len()
    }

    /// Bytes held by the index.
    pub fn bytes(&self) -> usize {
        self.top.len() * 8
            + self.rank.len() * 4
            + self.near.len() * 8
            + self.mask.len() * 8
            + self.base.bytes()
    }

    /// Slot of voxel `(i, j, k)` (inside the grid), or `EMPTY`.
    #[inline]
    pub fn slot(&self, i: u32, j: u32, k: u32) -> u32 {
        let bpe = self.bricks_per_edge;
        let (m, base) = self.brick((i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK)));
        let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
        if m & (1 << local) == 0 {
            return EMPTY;
        }
        base + (m & ((1u64 << local) - 1)).count_ones()
    }

    /// Whether a trilinear lookup at grid point `g` can see an occupied voxel (by
    /// bricks: a superset of the voxels that can).
    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        let n = self.n as f32;
        if !(g.x >= 0.0 && g.y >= 0.0 && g.z >= 0.0 && g.x < n && g.y < n && g.z < n) {
            return false;
        }
        let bpe = self.bricks_per_edge;
        let b = (g.x as u32 / BRICK) + bpe * ((g.y as u32 / BRICK) + bpe * (g.z as u32 / BRICK));
        self.near[b as usize / 64] & (1 << (b % 64)) != 0
    }

    /// The stored brick at brick position `b`: `(occupancy mask, slots before it)`,
    /// or an empty mask.
    #[inline]
    fn brick(&self, b: u32) -> (u64, u32) {
        let word = self.top[b as usize / 64];
        let bit = b % 64;
        if word & (1 << bit) == 0 {
            return (0, 0);
        }
        let id = (self.rank[b as usize / 64] + (word & ((1u64 << bit) - 1)).count_ones()) as usize;
        (self.mask[id], self.base.get(id) as u32)
    }

    /// The trilinear corners of grid point `g`, clamped to the edge voxels (as
    /// [`super::sparse::SparseIndex::corners`], and the same slots as
    /// [`CompactIndex::slot`] of each corner). The eight corners span one brick per
    /// axis three times in four, so each brick they touch is looked up once (about
    /// two lookups per call instead of eight).
    #[inline]
    pub fn corners(&self, g: Vec3) -> Corners {
        let p = g - Vec3::splat(0.5);
        let f = p.floor();
        let t = p - f;
        let n = self.n as i64;
        let bpe = self.bricks_per_edge;
        let weights = |weight: &mut [f32; 8]| {
            for (c, w) in weight.iter_mut().enumerate() {
                let wx = if c & 1 == 1 { t.x } else { 1.0 - t.x };
                let wy = if (c >> 1) & 1 == 1 { t.y } else { 1.0 - t.y };
                let wz = if (c >> 2) & 1 == 1 { t.z } else { 1.0 - t.z };
                *w = wx * wy * wz;
            }
        };
        let mut slots = [EMPTY; 8];
        let mut weight = [0.0f32; 8];
        // Fast path: all eight corners inside the grid and inside one brick (three
        // times in four per axis): one brick lookup, and one mask test for the
        // common case of no occupied corner.
        let (i0, j0, k0) = (f.x as i64, f.y as i64, f.z as i64);
        let inner = |a: i64| a >= 0 && a + 1 < n && a % BRICK as i64 != BRICK as i64 - 1;
        if inner(i0) && inner(j0) && inner(k0) {
            let (i, j, k) = (i0 as u32, j0 as u32, k0 as u32);
            let (mask, base) = self.brick((i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK)));
            let l = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
            // The 2 x 2 x 2 block of bits at local voxel l (x fastest, 4 x 4 x 4).
            if mask & (0x0033_0033u64 << l) == 0 {
                return Corners {
                    slot: slots,
                    weight,
                };
            }
            for (c, slot) in slots.iter_mut().enumerate() {
                let local = l
                    + (c as u32 & 1)
                    + BRICK * ((c as u32 >> 1) & 1)
                    + BRICK * BRICK * ((c as u32 >> 2) & 1);
                if mask & (1 << local) != 0 {
                    *slot = base + (mask & ((1u64 << local) - 1)).count_ones();
                }
            }
            weights(&mut weight);
            return Corners {
                slot: slots,
                weight,
            };
        }
        let pair = |x: f32| {
            let i0 = x as i64;
            [i0.clamp(0, n - 1) as u32, (i0 + 1).clamp(0, n - 1) as u32]
        };
        let (is, js, ks) = (pair(f.x), pair(f.y), pair(f.z));
        // Per axis: whether the second index lies in the next brick.
        let second = |v: [u32; 2]| (v[1] / BRICK != v[0] / BRICK) as usize;
        let (sx, sy, sz) = (second(is), second(js), second(ks));
        let mut cache: [Option<(u64, u32)>; 8] = [None; 8];
        let mut any = false;
        for (c, slot) in slots.iter_mut().enumerate() {
            let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let (i, j, k) = (is[di], js[dj], ks[dk]);
            let key = (di & sx) | ((dj & sy) << 1) | ((dk & sz) << 2);
            let (mask, base) = *cache[key].get_or_insert_with(|| {
                self.brick((i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK)))
            });
            let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
            if mask & (1 << local) != 0 {
                *slot = base + (mask & ((1u64 << local) - 1)).count_ones();
                any = true;
            }
        }
        // Most lookups near a flake's surface meet no occupied corner: no weights
        // for them (an empty corner's weight is never read).
        if any {
            weights(&mut weight);
        }
        Corners {
            slot: slots,
            weight,
        }
    }
}

/// Per-slot indices into a palette, in the narrowest width that holds them.
#[derive(Debug, Clone)]
pub enum Indices {
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
}

impl Indices {
    /// `ids`, each below `codes`.
    fn new(ids: Vec<u32>, codes: usize) -> Indices {
        if codes <= 1 << 8 {
            Indices::U8(ids.into_iter().map(|i| i as u8).collect())
        } else if codes <= 1 << 16 {
            Indices::U16(ids.into_iter().map(|i| i as u16).collect())
        } else {
            Indices::U32(ids)
        }
    }

    #[inline]
    fn get(&self, s: usize) -> usize {
        match self {
            Indices::U8(v) => v[s] as usize,
            Indices::U16(v) => v[s] as usize,
            Indices::U32(v) => v[s] as usize,
        }
    }

    fn bytes(&self) -> usize {
        match self {
            Indices::U8(v) => v.len(),
            Indices::U16(v) => v.len() * 2,
            Indices::U32(v) => v.len() * 4,
        }
    }

    fn len(&self) -> usize {
        match self {
            Indices::U8(v) => v.len(),
            Indices::U16(v) => v.len(),
            Indices::U32(v) => v.len(),
        }
    }
}

/// A level's distinct codes (variable length, 16-bit words) and each slot's code.
#[derive(Debug, Clone)]
pub struct Palette {
    /// Code `c` is `bytes[start[c]..start[c + 1]]`.
    start: Indices,
    bytes: Vec<u8>,
    index: Indices,
}

impl Palette {
    /// The palette of `codes`, one per slot (equal codes stored once, numbered in
    /// order of first appearance).
    fn new(codes: impl Iterator<Item = Vec<u8>>) -> Palette {
        let mut ids = Vec::new();
        let mut seen: HashMap<Vec<u8>, u32> = HashMap::new();
        let mut start = vec![0u32];
        let mut bytes = Vec::new();
        for code in codes {
            let next = seen.len() as u32;
            let id = *seen.entry(code).or_insert_with_key(|c| {
                bytes.extend_from_slice(c);
                start.push(bytes.len() as u32);
                next
            });
            ids.push(id);
        }
        let distinct = start.len() - 1;
        let end = bytes.len() + 1;
        Palette {
            start: Indices::new(start, end),
            bytes,
            index: Indices::new(ids, distinct),
        }
    }

    /// A palette from its distinct codes and each slot's code id (each below
    /// `codes.len()`).
    pub fn from_parts(codes: &[Vec<u8>], ids: Vec<u32>) -> Palette {
        let mut start = vec![0u32];
        let mut bytes = Vec::new();
        for c in codes {
            bytes.extend_from_slice(c);
            start.push(bytes.len() as u32);
        }
        let end = bytes.len() + 1;
        Palette {
            start: Indices::new(start, end),
            bytes,
            index: Indices::new(ids, codes.len()),
        }
    }

    /// Distinct code `c`.
    pub fn distinct(&self, c: usize) -> &[u8] {
        &self.bytes[self.start.get(c)..self.start.get(c + 1)]
    }

    /// The code id of every slot.
    pub fn ids(&self) -> Vec<u32> {
        (0..self.index.len())
            .map(|s| self.index.get(s) as u32)
            .collect()
    }

    /// The code of slot `s`.
    #[inline]
    fn code(&self, s: usize) -> &[u8] {
        let c = self.index.get(s);
        &self.bytes[self.start.get(c)..self.start.get(c + 1)]
    }

    /// Distinct codes.
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn bytes(&self) -> usize {
        self.start.bytes() + self.bytes.len() + self.index.bytes()
    }
}

/// What every quantised level holds: the index, a scale and a code per slot.
#[derive(Debug, Clone)]
pub struct QStore {
    pub index: CompactIndex,
    scale: Scales,
    palette: Palette,
}

impl QStore {
    /// `scale[s]` and `code[s]` for the float level's slot `s` (its voxel `cells[s]`).
    fn new(n: u32, cells: &[u32], scale: &[f32], codes: Vec<Vec<u8>>) -> QStore {
        let (index, order) = CompactIndex::new(n, cells);
        let mut codes: Vec<Option<Vec<u8>>> = codes.into_iter().map(Some).collect();
        let palette = Palette::new(
            order
                .iter()
                .map(|&s| codes[s as usize].take().expect("each slot once")),
        );
        QStore {
            index,
            scale: Scales::new(&order.iter().map(|&s| scale[s as usize]).collect::<Vec<_>>()),
            palette,
        }
    }

    /// A store from its parts (one scale code and one id per slot of `index`).
    pub fn from_parts(index: CompactIndex, scale: Scales, palette: Palette) -> QStore {
        QStore {
            index,
            scale,
            palette,
        }
    }

    pub fn scales(&self) -> &Scales {
        &self.scale
    }

    pub fn palette(&self) -> &Palette {
        &self.palette
    }

    #[inline]
    fn scale(&self, s: usize) -> f32 {
        self.scale.get(s)
    }

    /// The largest relative error of a voxel's scale.
    pub fn scale_error(&self) -> f32 {
        self.scale.relative_error()
    }

    #[inline]
    fn code(&self, s: usize) -> &[u8] {
        self.palette.code(s)
    }

    /// Distinct codes of the level.
    pub fn codes(&self) -> usize {
        self.palette.len()
    }

    pub fn bytes(&self) -> usize {
        self.index.bytes() + self.scale.bytes() + self.palette.bytes()
    }

    /// Where the bytes go: (index, scales, palette codes, per-voxel code ids).
    pub fn parts(&self) -> [usize; 4] {
        [
            self.index.bytes(),
            self.scale.bytes(),
            self.palette.start.bytes() + self.palette.bytes.len(),
            self.palette.index.bytes(),
        ]
    }
}

/// A quantised level of any method.
#[derive(Debug, Clone)]
pub enum QLevel {
    Isotropic(QIso),
    Basic(QBasic),
    Improved(QImproved),
}

/// Grid placement shared by the quantised levels.
#[derive(Debug, Clone, Copy)]
pub struct Placement {
    /// Stored resolution (voxels per edge), halo included.
    pub n: u32,
    pub halo: u32,
    pub level: u32,
}

impl QLevel {
    pub fn method(&self) -> Method {
        match self {
            QLevel::Isotropic(_) => Method::Isotropic,
            QLevel::Basic(_) => Method::Basic,
            QLevel::Improved(_) => Method::Improved,
        }
    }

    pub fn placement(&self) -> Placement {
        match self {
            QLevel::Isotropic(t) => t.at,
            QLevel::Basic(t) => t.at,
            QLevel::Improved(t) => t.at,
        }
    }

    pub fn store(&self) -> &QStore {
        match self {
            QLevel::Isotropic(t) => &t.store,
            QLevel::Basic(t) => &t.store,
            QLevel::Improved(t) => &t.store,
        }
    }

    pub fn bytes(&self) -> usize {
        match self {
            QLevel::Isotropic(t) => t.store.bytes(),
            QLevel::Basic(t) => t.store.bytes(),
            QLevel::Improved(t) => t.store.bytes() + t.sides.bytes(),
        }
    }

    pub fn peak_density(&self) -> f32 {
        match self {
            QLevel::Isotropic(t) => t.peak,
            QLevel::Basic(t) => t.peak,
            QLevel::Improved(t) => t.peak,
        }
    }

    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        self.store().index.maybe_occupied(g)
    }

    /// The area-weighted normal tensor around `g` (see [`super::Texture::normal`]).
    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        match self {
            QLevel::Isotropic(t) => t.lookup(g).tensor,
            QLevel::Basic(t) => t.normal_tensor(g),
            QLevel::Improved(t) => t.normal_tensor(g),
        }
    }
}

/// A quantised isotropic level.
#[derive(Debug, Clone)]
pub struct QIso {
    pub at: Placement,
    pub store: QStore,
    coloured: bool,
    peak: f32,
}

impl QIso {
    pub fn from_float(t: &IsoLevel) -> QIso {
        let mut cells = Vec::new();
        let mut scale = Vec::new();
        let mut codes = Vec::new();
        let coloured = t.colour.is_some();
        for (c, (&d, m)) in t.density.iter().zip(&t.tensor).enumerate() {
            let trace = m[0] + m[1] + m[2];
            if d <= 0.0 && trace <= 0.0 {
                continue;
            }
            let s = d.max(trace);
            let q = s;
            let mut code = Vec::with_capacity(if coloured { 20 } else { 8 });
            code.push(unorm(d / q));
            code.push(unorm(trace / q));
            let inv = if trace > 0.0 { 1.0 / trace } else { 0.0 };
            code.extend(m[..3].iter().map(|&x| unorm(x * inv)));
            code.extend(m[3..].iter().map(|&x| half_snorm(x * inv)));
            if let Some(colour) = &t.colour {
                let sum = Vec3::from_array(colour[c]);
                let mean = if trace > 0.0 { sum * inv } else { Vec3::ONE };
                for x in mean.to_array() {
                    push_f32(&mut code, x);
                }
            }
            cells.push(c as u32);
            scale.push(s);
            codes.push(code);
        }
        let store = QStore::new(t.n, &cells, &scale, codes);
        let at = Placement {
            n: t.n,
            halo: t.halo,
            level: t.level,
        };
        QIso::from_store(at, store, coloured)
    }

    /// A level from its store; the peak density is derived.
    pub fn from_store(at: Placement, store: QStore, coloured: bool) -> QIso {
        let mut q = QIso {
            at,
            store,
            coloured,
            peak: 0.0,
        };
        q.peak = (0..q.store.index.slots())
            .map(|s| q.voxel(s).0)
            .fold(0.0, f32::max);
        q
    }

    /// Bytes of a code (see the module docs).
    pub fn code_len(coloured: bool) -> usize {
        if coloured {
            20
        } else {
            8
        }
    }

    pub fn coloured(&self) -> bool {
        self.coloured
    }

    /// Density, normal tensor and colour sum of slot `s`.
    #[inline]
    fn voxel(&self, s: usize) -> (f32, [f32; 6], Vec3) {
        let k = self.store.scale(s);
        let c = self.store.code(s);
        let d = k * unorm_value(c[0]);
        let a = k * unorm_value(c[1]);
        let m = [
            a * unorm_value(c[2]),
            a * unorm_value(c[3]),
            a * unorm_value(c[4]),
            a * half_snorm_value(c[5]),
            a * half_snorm_value(c[6]),
            a * half_snorm_value(c[7]),
        ];
        let colour = if self.coloured {
            Vec3::new(f32_at(c, 8), f32_at(c, 12), f32_at(c, 16)) * a
        } else {
            Vec3::ZERO
        };
        (d, m, colour)
    }

    #[inline]
    pub fn density(&self, g: Vec3) -> f32 {
        if !self.store.index.maybe_occupied(g) {
            return 0.0;
        }
        let c = self.store.index.corners(g);
        let mut density = 0.0;
        for (s, w) in c.occupied() {
            density += self.store.scale(s) * unorm_value(self.store.code(s)[0]) * w;
        }
        density
    }

    /// As [`IsoLevel::lookup`].
    #[inline]
    pub fn lookup(&self, g: Vec3) -> IsoSample {
        let mut out = IsoSample {
            density: 0.0,
            tensor: [0.0; 6],
            colour: Vec3::ONE,
        };
        if !self.store.index.maybe_occupied(g) {
            return out;
        }
        let mut sum = Vec3::ZERO;
        for (s, w) in self.store.index.corners(g).occupied() {
            let (d, m, colour) = self.voxel(s);
            out.density += d * w;
            for (a, b) in out.tensor.iter_mut().zip(m) {
                *a += b * w;
            }
            sum += colour * w;
        }
        if self.coloured {
            let area = out.tensor[0] + out.tensor[1] + out.tensor[2];
            out.colour = if area > 0.0 { sum / area } else { Vec3::ONE };
        }
        out
    }
}

/// A quantised basic level.
#[derive(Debug, Clone)]
pub struct QBasic {
    pub at: Placement,
    pub dirs: Arc<SphereDirs>,
    pub interpolation: Interpolation,
    pub store: QStore,
    coloured: bool,
    snow: Side,
    peak: f32,
}

impl QBasic {
    pub fn from_float(t: &BasicLevel) -> QBasic {
        let np = t.dirs.len();
        let cells = t.index.cells();
        let coloured = t.shade_sides.is_some();
        let mut scale = Vec::with_capacity(cells.len());
        let mut codes = Vec::with_capacity(cells.len());
        for s in 0..cells.len() {
            let sphere = &t.density[s * np..(s + 1) * np];
            let r = t.start[s] as usize..t.start[s + 1] as usize;
            let points = &t.shade[r.clone()];
            let top = sphere
                .iter()
                .copied()
                .chain(points.iter().map(|p| p.area))
                .fold(0.0f32, f32::max);
            let inv = if top > 0.0 { 1.0 / top } else { 0.0 };
            let mut code = Vec::with_capacity(np + 2 + points.len() * 23);
            code.extend(sphere.iter().map(|&x| unorm(x * inv)));
            push_u16(&mut code, points.len() as u16);
            for (k, p) in points.iter().enumerate() {
                push_u16(&mut code, p.point as u16);
                code.push(unorm(p.area * inv));
                if let Some(ss) = &t.shade_sides {
                    let side = ss[r.start + k];
                    for x in [
                        side.colour.x,
                        side.colour.y,
                        side.colour.z,
                        side.specular,
                        side.phong,
                    ] {
                        push_f32(&mut code, x);
                    }
                }
            }
            scale.push(top);
            codes.push(code);
        }
        let store = QStore::new(t.n, &cells, &scale, codes);
        let at = Placement {
            n: t.n,
            halo: t.halo,
            level: t.level,
        };
        QBasic::from_store(at, t.dirs.clone(), t.interpolation, store, coloured, t.snow)
    }

    /// A level from its store; the peak density is derived as
    /// [`BasicLevel::build`] derives it.
    pub fn from_store(
        at: Placement,
        dirs: Arc<SphereDirs>,
        interpolation: Interpolation,
        store: QStore,
        coloured: bool,
        snow: Side,
    ) -> QBasic {
        let np = dirs.len();
        let mut q = QBasic {
            at,
            dirs,
            interpolation,
            store,
            coloured,
            snow,
            peak: 0.0,
        };
        let peak = (0..q.store.index.slots())
            .map(|s| {
                let k = q.store.scale(s);
                q.store.code(s)[..np]
                    .iter()
                    .map(|&c| k * unorm_value(c))
                    .fold(0.0, f32::max)
            })
            .fold(0.0, f32::max);
        q.peak = if q.interpolation == Interpolation::Source {
            peak * super::basic::source_weight_bound(&q.dirs)
        } else {
            peak
        };
        q
    }

    /// Whether a code is well formed for `np` orientations: the sphere, a point
    /// count, and per point an index below `np` and an area (and a side when
    /// coloured).
    pub fn check_code(c: &[u8], np: usize, coloured: bool) -> Result<(), String> {
        if c.len() < np + 2 {
            return Err(format!(
                "a code of {} bytes; a sphere of {np} needs {}",
                c.len(),
                np + 2
            ));
        }
        let count = u16_at(c, np) as usize;
        let stride = if coloured { 23 } else { 3 };
        if c.len() != np + 2 + count * stride {
            return Err(format!(
                "a code of {} bytes for {count} shading points; allowed: {}",
                c.len(),
                np + 2 + count * stride
            ));
        }
        for p in 0..count {
            let at = np + 2 + p * stride;
            let point = u16_at(c, at) as usize;
            if point >= np {
                return Err(format!("shading point {point} of a {np}-point sphere"));
            }
            if coloured
                && (at + 3..at + 23)
                    .step_by(4)
                    .any(|i| !f32_at(c, i).is_finite())
            {
                return Err("a side that is not finite".to_string());
            }
        }
        Ok(())
    }

    pub fn coloured(&self) -> bool {
        self.coloured
    }

    pub fn snow(&self) -> Side {
        self.snow
    }

    fn side_stride(&self) -> usize {
        if self.coloured {
            23
        } else {
            3
        }
    }

    #[inline]
    fn slot_density(&self, s: usize, weights: &[(u32, f32)]) -> f32 {
        let c = self.store.code(s);
        let sum: f32 = weights
            .iter()
            .map(|&(i, w)| unorm_value(c[i as usize]) * w)
            .sum();
        sum * self.store.scale(s)
    }

    /// Trilinear density (21) at `g`.
    #[inline]
    pub fn density(&self, g: Vec3, weights: &[(u32, f32)]) -> f32 {
        if !self.store.index.maybe_occupied(g) {
            return 0.0;
        }
        self.store
            .index
            .corners(g)
            .occupied()
            .map(|(s, w)| w * self.slot_density(s, weights))
            .sum()
    }

    /// Visits each shading point of slot `s`: (point index, area, side).
    #[inline]
    fn points(&self, s: usize, mut f: impl FnMut(usize, f32, Side)) {
        let np = self.dirs.len();
        let c = self.store.code(s);
        let k = self.store.scale(s);
        let count = u16_at(c, np) as usize;
        let stride = self.side_stride();
        for p in 0..count {
            let at = np + 2 + p * stride;
            let side = if self.coloured {
                Side {
                    colour: Vec3::new(f32_at(c, at + 3), f32_at(c, at + 7), f32_at(c, at + 11)),
                    specular: f32_at(c, at + 15),
                    phong: f32_at(c, at + 19),
                }
            } else {
                self.snow
            };
            f(u16_at(c, at) as usize, k * unorm_value(c[at + 2]), side);
        }
    }

    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        let mut t = [0.0f32; 6];
        if !self.store.index.maybe_occupied(g) {
            return t;
        }
        let points = self.dirs.set.dirs();
        for (s, w) in self.store.index.corners(g).occupied() {
            self.points(s, |p, area, _| {
                super::add_outer(&mut t, points[p], w * area);
            });
        }
        t
    }

    /// As [`BasicLevel::lookup`].
    #[inline]
    pub fn lookup(
        &self,
        g: Vec3,
        to_eye: Vec3,
        weights: &[(u32, f32)],
        to_light: Vec3,
        shading: &ShadingDesc,
    ) -> AnisoSample {
        let mut out = AnisoSample::default();
        if !self.store.index.maybe_occupied(g) {
            return out;
        }
        let e_dot_l = to_eye.dot(to_light);
        let dirs = self.dirs.set.dirs();
        for (s, w) in self.store.index.corners(g).occupied() {
            out.density += w * self.slot_density(s, weights);
            self.points(s, |p, area, side| {
                let normal = dirs[p];
                let cos_beta = normal.dot(to_eye);
                if cos_beta <= 0.0 {
                    return;
                }
                add_side(
                    &mut out,
                    w * area * cos_beta,
                    cos_beta,
                    normal.dot(to_light),
                    e_dot_l,
                    &side,
                    shading,
                );
            });
        }
        out
    }
}

/// A quantised improved level.
#[derive(Debug, Clone)]
pub struct QImproved {
    pub at: Placement,
    pub store: QStore,
    pub sides: SideTable,
    pub reduction: ReductionDesc,
    coloured: bool,
    peak: f32,
    pub max_entries: u32,
}

impl QImproved {
    pub fn from_float(t: &ImprovedLevel) -> QImproved {
        let cells = t.index.cells();
        let coloured = t.entry_sides.is_some();
        let mut scale = Vec::with_capacity(cells.len());
        let mut codes = Vec::with_capacity(cells.len());
        for s in 0..cells.len() {
            let (entries, s_a) = t.voxel(s);
            let first = t.start[s] as usize;
            let top = entries.iter().map(|e| e.area).fold(s_a, f32::max);
            let inv = if top > 0.0 { 1.0 / top } else { 0.0 };
            let mut code = Vec::with_capacity(3 + entries.len() * 11 + 12);
            push_u16(&mut code, entries.len() as u16);
            for (k, e) in entries.iter().enumerate() {
                code.extend(oct_encode(e.normal));
                code.push(unorm(e.area * inv));
                if let Some(es) = &t.entry_sides {
                    let [f, b] = es[first + k];
                    push_u32(&mut code, f);
                    push_u32(&mut code, b);
                }
            }
            code.push(unorm(s_a * inv));
            if let Some(lc) = &t.lump_colour {
                for x in lc[s] {
                    push_f32(&mut code, x);
                }
            }
            scale.push(top);
            codes.push(code);
        }
        let store = QStore::new(t.n, &cells, &scale, codes);
        let at = Placement {
            n: t.n,
            halo: t.halo,
            level: t.level,
        };
        QImproved::from_store(at, store, t.sides.clone(), t.reduction.clone(), coloured)
    }

    /// A level from its store; the peak density and the most entries per voxel are
    /// derived.
    pub fn from_store(
        at: Placement,
        store: QStore,
        sides: SideTable,
        reduction: ReductionDesc,
        coloured: bool,
    ) -> QImproved {
        let mut q = QImproved {
            at,
            store,
            sides,
            reduction,
            coloured,
            peak: 0.0,
            max_entries: 0,
        };
        let c3 = q.reduction.c3;
        let (mut peak, mut most) = (0.0f32, 0u32);
        for s in 0..q.store.index.slots() {
            let (mut kept, mut count) = (0.0f32, 0u32);
            let s_a = q.entries(s, |_, area, _| {
                kept += area;
                count += 1;
            });
            peak = peak.max(kept + c3 * s_a);
            most = most.max(count);
        }
        q.peak = peak;
        q.max_entries = most;
        q
    }

    /// Whether a code is well formed: the entry count, per entry a normal and an
    /// area (and two side ids below `sides` when coloured), `S_a`, and `Kd_a` when
    /// coloured.
    pub fn check_code(c: &[u8], sides: usize, coloured: bool) -> Result<(), String> {
        if c.len() < 3 {
            return Err(format!("a code of {} bytes; allowed: at least 3", c.len()));
        }
        let count = u16_at(c, 0) as usize;
        let stride = if coloured { 11 } else { 3 };
        let want = 3 + count * stride + if coloured { 12 } else { 0 };
        if c.len() != want {
            return Err(format!(
                "a code of {} bytes for {count} entries; allowed: {want}",
                c.len()
            ));
        }
        if coloured {
            for e in 0..count {
                let at = 2 + e * stride;
                for id in [u32_at(c, at + 3), u32_at(c, at + 7)] {
                    if id as usize >= sides {
                        return Err(format!("side {id} of {sides}"));
                    }
                }
            }
            let at = 3 + count * stride;
            if (0..3).any(|i| !f32_at(c, at + 4 * i).is_finite()) {
                return Err("a lumped colour that is not finite".to_string());
            }
        }
        Ok(())
    }

    pub fn coloured(&self) -> bool {
        self.coloured
    }

    fn stride(&self) -> usize {
        if self.coloured {
            11
        } else {
            3
        }
    }

    /// Visits each kept entry of slot `s`: (normal, area, side ids); returns `S_a`.
    #[inline]
    fn entries(&self, s: usize, mut f: impl FnMut(Vec3, f32, [u32; 2])) -> f32 {
        let c = self.store.code(s);
        let k = self.store.scale(s);
        let count = u16_at(c, 0) as usize;
        let stride = self.stride();
        for e in 0..count {
            let at = 2 + e * stride;
            let sides = if self.coloured {
                [u32_at(c, at + 3), u32_at(c, at + 7)]
            } else {
                [0, 0]
            };
            f(
                oct_decode([c[at], c[at + 1]]),
                k * unorm_value(c[at + 2]),
                sides,
            );
        }
        k * unorm_value(c[2 + count * stride])
    }

    /// `Kd_a` of slot `s` (white when not coloured).
    #[inline]
    fn lump_colour(&self, s: usize) -> Vec3 {
        if !self.coloured {
            return Vec3::ONE;
        }
        let c = self.store.code(s);
        let at = 3 + u16_at(c, 0) as usize * self.stride();
        Vec3::new(f32_at(c, at), f32_at(c, at + 4), f32_at(c, at + 8))
    }

    #[inline]
    fn slot_density(&self, s: usize, dir: Vec3) -> f32 {
        let mut d = 0.0;
        let s_a = self.entries(s, |n, area, _| d += area * n.dot(dir).abs());
        d + self.reduction.c3 * s_a
    }

    #[inline]
    pub fn density(&self, g: Vec3, dir: Vec3) -> f32 {
        if !self.store.index.maybe_occupied(g) {
            return 0.0;
        }
        self.store
            .index
            .corners(g)
            .occupied()
            .map(|(s, w)| w * self.slot_density(s, dir))
            .sum()
    }

    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        let mut t = [0.0f32; 6];
        if !self.store.index.maybe_occupied(g) {
            return t;
        }
        for (s, w) in self.store.index.corners(g).occupied() {
            self.entries(s, |n, area, _| super::add_outer(&mut t, n, w * area));
        }
        t
    }

    /// As [`ImprovedLevel::lookup`].
    #[inline]
    pub fn lookup(
        &self,
        g: Vec3,
        to_eye: Vec3,
        to_light: Vec3,
        shading: &ShadingDesc,
    ) -> AnisoSample {
        let mut out = AnisoSample::default();
        if !self.store.index.maybe_occupied(g) {
            return out;
        }
        let e_dot_l = to_eye.dot(to_light);
        let snow = self.sides.sides[0];
        let red = &self.reduction;
        for (s, w) in self.store.index.corners(g).occupied() {
            let s_a = self.entries(s, |normal, area, [f, b]| {
                let de = normal.dot(to_eye);
                let dl = normal.dot(to_light);
                out.density += w * area * de.abs();
                if de == 0.0 {
                    return;
                }
                let side = if self.coloured {
                    &self.sides.sides[if de > 0.0 { f } else { b } as usize]
                } else {
                    &snow
                };
                let sign = de.signum();
                add_side(
                    &mut out,
                    w * area * de.abs(),
                    de.abs(),
                    dl * sign,
                    e_dot_l,
                    side,
                    shading,
                );
            });
            if s_a > 0.0 {
                let kd = self.lump_colour(s) * shading.c_diffuse;
                out.density += w * red.c3 * s_a;
                out.lit += kd * (w * red.c1 * red.c2 * s_a);
                out.ambient += kd * (w * red.c1 * s_a);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn scales_keep_their_relative_error_bound() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        for octaves in [0.0f32, 3.0, 10.0, 30.0] {
            let values: Vec<f32> = (0..10_000)
                .map(|_| r.random_range(-octaves..0.0001f32).exp2())
                .chain([0.0])
                .collect();
            let s = Scales::new(&values);
            let bound = s.relative_error();
            assert!(bound <= 0.0139, "{bound}");
            let top = values.iter().copied().fold(0.0, f32::max);
            for (i, &x) in values.iter().enumerate() {
                let y = s.get(i);
                if x < top * (-SCALE_OCTAVES).exp2() / (1.0 + bound) {
                    assert!(
                        y == 0.0 || (y / x - 1.0).abs() <= bound * 1.001,
                        "{x} -> {y}"
                    );
                } else {
                    assert!((y / x - 1.0).abs() <= bound * 1.001, "{x} -> {y}");
                }
            }
        }
    }

    #[test]
    fn octahedral_normals_come_back_within_their_bound() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(6);
        let mut worst = 0.0f32;
        for _ in 0..100_000 {
            let v = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            let Some(n) = v.try_normalize() else { continue };
            let back = oct_decode(oct_encode(n));
            worst = worst.max(n.cross(back).length());
            assert!(n.dot(back) > 0.0);
        }
        eprintln!("octahedral: worst angle {worst} rad");
        assert!(worst < OCT_ERROR, "{worst}");
        for n in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
            assert!((oct_decode(oct_encode(n)) - n).length() < 1e-6, "{n}");
        }
    }

    #[test]
    fn the_compact_index_finds_every_voxel_and_nothing_else() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for n in [1u32, 3, 9, 34, 66] {
            let total = n * n * n;
            let mut cells: Vec<u32> = (0..total / 7 + 1)
                .map(|_| r.random_range(0..total))
                .collect();
            cells.sort_unstable();
            cells.dedup();
            let (idx, order) = CompactIndex::new(n, &cells);
            assert_eq!(idx.slots(), cells.len());
            let mut seen = vec![false; cells.len()];
            for c in 0..total {
                let s = idx.slot(c % n, (c / n) % n, c / (n * n));
                match cells.binary_search(&c) {
                    Ok(pos) => {
                        assert_eq!(order[s as usize] as usize, pos);
                        seen[s as usize] = true;
                    }
                    Err(_) => assert_eq!(s, EMPTY),
                }
            }
            assert!(seen.iter().all(|&b| b));
        }
    }

    #[test]
    fn the_compact_corners_are_the_slots_of_each_corner() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        for n in [1u32, 5, 17, 34] {
            let total = n * n * n;
            let mut cells: Vec<u32> = (0..total / 3 + 1)
                .map(|_| r.random_range(0..total))
                .collect();
            cells.sort_unstable();
            cells.dedup();
            let (idx, _) = CompactIndex::new(n, &cells);
            for _ in 0..4000 {
                // Inside, on brick edges and beyond the grid (clamped).
                let g = Vec3::new(
                    r.random_range(-1.0..n as f32 + 1.0),
                    r.random_range(-1.0..n as f32 + 1.0),
                    r.random_range(-1.0..n as f32 + 1.0),
                );
                let fast = idx.corners(g);
                let each = super::super::sparse::corners_in(g, n, |i, j, k| idx.slot(i, j, k));
                assert_eq!(fast.slot, each.slot, "{g}");
                let a: Vec<_> = fast.occupied().collect();
                let b: Vec<_> = each.occupied().collect();
                assert_eq!(a, b, "{g}");
            }
        }
    }
}
