//! The improved anisotropic 3D texture (docs/method.md §6): per voxel, the exact
//! normals of its own sub-polygons, density by (23), shading by (20), and the data
//! reduction of (24) and (25).
//!
//! - Entries: one per distinct normal of the voxel's sub-polygons. A sub-polygon
//!   joins an entry when their normals lie within `[texture] merge_angle_deg` of each
//!   other (either orientation; a flipped one swaps its sides) and its two sides have
//!   the same materials; the entry's normal is then the area-weighted mean. Each entry
//!   holds both sides of its polygons (§8 item 4): the front shades from
//!   `N`'s half-space, the back from `-N`'s, and the area enters the density once.
//! - Reduction (`[reduction]`): entries are kept largest area first, while fewer than
//!   `max_entries` are kept and their share of the voxel's area is below
//!   `kept_fraction`; the rest become `S_a` (summed area) and `Kd_a` (area-weighted
//!   mean of both sides' colours), drawn by `C_1 S_a Kd_a (C_2 I + I_a)` in (24) and
//!   `C_3 S_a` in (25). Kept area plus `S_a` is always the voxel's whole area.
//! - Storage is sparse (see [`super::sparse`]): per occupied voxel a range of entries
//!   (normal, area: 16 bytes; plus two 4-byte side ids when the mesh is not all snow), `S_a`,
//!   and `Kd_a` when coloured.

use std::collections::HashMap;

use glam::Vec3;

use super::aniso::{add_side, by_voxel, cut_level, AnisoSample, SideTable};
use super::sparse::SparseIndex;
use super::GridFrame;
use crate::config::{ReductionDesc, ShadingDesc, TextureDesc};
use crate::flake::Prototype;

/// One distinct normal of a voxel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    /// Unit normal of the front side.
    pub normal: Vec3,
    /// Relative area `S_i` (finest-edge units, see [`super::aniso`]).
    pub area: f32,
}

/// Entries in a voxel from which merging searches a grid instead of scanning.
const GRID_FROM: usize = 32;

/// The cell of unit vector `v` in a grid of cell size `cell` over normal space.
fn cell_of(v: Vec3, cell: f32) -> [i32; 3] {
    (v / cell).floor().as_ivec3().to_array()
}

/// One level of an improved texture.
#[derive(Debug, Clone)]
pub struct ImprovedLevel {
    /// Stored resolution (voxels per edge), halo included.
    pub n: u32,
    pub halo: u32,
    pub level: u32,
    pub(super) index: SparseIndex,
    /// Slot `s` owns `entries[start[s]..start[s + 1]]`.
    pub(super) start: Vec<u32>,
    pub(super) entries: Vec<Entry>,
    /// (front, back) side of each entry, when the mesh is not all snow.
    pub(super) entry_sides: Option<Vec<[u32; 2]>>,
    /// `S_a` per slot.
    pub(super) lump_area: Vec<f32>,
    /// `Kd_a` colour per slot, when the mesh is not all snow.
    pub(super) lump_colour: Option<Vec<[f32; 3]>>,
    pub(super) sides: SideTable,
    pub(super) reduction: ReductionDesc,
    pub(super) peak: f32,
    /// The most entries any voxel keeps.
    pub max_entries: u32,
}

/// An entry while the voxel is gathered, with its sides and colour sum.
#[derive(Debug, Clone, Copy)]
struct Gather {
    normal_sum: Vec3,
    first: Vec3,
    area: f32,
    sides: (u32, u32),
}

impl ImprovedLevel {
    /// Level `level`, cut straight from the prototype's polygons.
    pub fn build(
        proto: &Prototype,
        frame: GridFrame,
        level: u32,
        texture: &TextureDesc,
        shading: &ShadingDesc,
    ) -> ImprovedLevel {
        let sides = SideTable::new(&proto.materials, shading);
        let cut = cut_level(&proto.mesh, frame, level);
        // Normals within the merge angle: |a x b| <= sin(angle) with a . b > 0 (the
        // cross product keeps small angles that an f32 cosine would round away).
        let angle = texture
            .merge_angle_deg
            .to_radians()
            .min(std::f32::consts::FRAC_PI_4);
        let sin_merge = angle.sin();
        let cell = (2.0 * (0.5 * angle).sin()).max(1e-3);
        let mut grid: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        let reduction = texture.reduction.for_level(level);
        let max_kept = reduction.max_entries_at(0);
        let mut cells = Vec::new();
        let mut start = vec![0u32];
        let mut entries = Vec::new();
        let mut entry_sides = sides.coloured.then(Vec::new);
        let mut lump_area = Vec::new();
        let mut lump_colour = sides.coloured.then(Vec::new);
        let mut peak = 0.0f32;
        let mut max_entries = 0;
        let mut gather: Vec<Gather> = Vec::new();
        for voxel in by_voxel(&cut.pieces) {
            // Step 1: merge equal normals with equal sides.
            gather.clear();
            grid.clear();
            for p in voxel {
                let (f, b) = sides.of(p.polygon);
                // The first entry (in gather order) within the merge angle: a scan
                // while the voxel has few entries, then a grid over normal space
                // whose cells are at least the angle's chord wide (the 27 cells
                // around `n` and around `-n`), so that thousands of distinct normals
                // in one voxel stay linear.
                let matches = |g: &Gather, dir: Vec3, want: (u32, u32)| {
                    g.sides == want
                        && g.first.dot(dir) > 0.0
                        && g.first.cross(dir).length() <= sin_merge
                };
                let candidates = [(1.0f32, p.normal, (f, b)), (-1.0, -p.normal, (b, f))];
                let mut found: Option<(usize, f32)> = None;
                if gather.len() < GRID_FROM {
                    found = gather.iter().enumerate().find_map(|(i, g)| {
                        candidates
                            .iter()
                            .find(|c| matches(g, c.1, c.2))
                            .map(|c| (i, c.0))
                    });
                } else {
                    if grid.is_empty() {
                        for (i, g) in gather.iter().enumerate() {
                            grid.entry(cell_of(g.first, cell))
                                .or_default()
                                .push(i as u32);
                        }
                    }
                    for (sign, dir, want) in candidates {
                        let c = cell_of(dir, cell);
                        for dz in -1..=1 {
                            for dy in -1..=1 {
                                for dx in -1..=1 {
                                    let key = [c[0] + dx, c[1] + dy, c[2] + dz];
                                    let Some(list) = grid.get(&key) else {
                                        continue;
                                    };
                                    for &i in list {
                                        if matches(&gather[i as usize], dir, want)
                                            && found.is_none_or(|(j, _)| (i as usize) < j)
                                        {
                                            found = Some((i as usize, sign));
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                match found {
                    Some((i, sign)) => {
                        let g = &mut gather[i];
                        g.normal_sum += p.normal * (sign * p.area);
                        g.area += p.area;
                    }
                    None => {
                        if !grid.is_empty() {
                            grid.entry(cell_of(p.normal, cell))
                                .or_default()
                                .push(gather.len() as u32);
                        }
                        gather.push(Gather {
                            normal_sum: p.normal * p.area,
                            first: p.normal,
                            area: p.area,
                            sides: (f, b),
                        });
                    }
                }
            }
            let total: f32 = gather.iter().map(|g| g.area).sum();
            if total.is_nan() || total <= 0.0 {
                continue;
            }
            // Step 2: keep the largest, lump the rest (stable order: ties keep
            // first appearance, which follows polygon order).
            gather.sort_by(|a, b| b.area.total_cmp(&a.area));
            // A fraction of 1 keeps everything: a sliver below one ulp of the running
            // sum would otherwise be lumped.
            let mut kept_area = 0.0f32;
            let mut kept = 0usize;
            let all = reduction.kept_fraction >= 1.0;
            while kept < gather.len()
                && (kept as u32) < max_kept
                && (all || kept_area < reduction.kept_fraction * total)
            {
                kept_area += gather[kept].area;
                kept += 1;
            }
            let mut s_a = 0.0f32;
            let mut kd_a = Vec3::ZERO;
            for g in &gather[kept..] {
                s_a += g.area;
                let (f, b) = g.sides;
                let c = sides.sides[f as usize].colour + sides.sides[b as usize].colour;
                kd_a += c * (0.5 * g.area);
            }
            // Step 3: store.
            cells.push(voxel[0].voxel);
            for g in &gather[..kept] {
                let normal = g.normal_sum.normalize_or(g.first);
                entries.push(Entry {
                    normal,
                    area: g.area,
                });
                if let Some(es) = entry_sides.as_mut() {
                    es.push([g.sides.0, g.sides.1]);
                }
            }
            start.push(entries.len() as u32);
            lump_area.push(s_a);
            if let Some(lc) = lump_colour.as_mut() {
                let c = if s_a > 0.0 { kd_a / s_a } else { Vec3::ONE };
                lc.push(c.to_array());
            }
            peak = peak.max(kept_area + reduction.c3 * s_a);
            max_entries = max_entries.max(kept as u32);
        }
        ImprovedLevel {
            n: cut.n,
            halo: cut.halo,
            level,
            index: SparseIndex::new(cut.n, &cells),
            start,
            entries,
            entry_sides,
            lump_area,
            lump_colour,
            sides,
            reduction,
            peak,
            max_entries,
        }
    }

    /// A level from its stored parts: `cells` the occupied voxels' linear indices
    /// (ascending), `start` their ranges of `entries` (`cells.len() + 1` values, each
    /// range in the kept order, largest area first), `entry_sides` and `lump_colour`
    /// when coloured, `lump_area` one `S_a` per cell. The sparse index, the peak
    /// density and the most entries per voxel are derived, as
    /// [`ImprovedLevel::build`] derives them.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn from_parts(
        n: u32,
        halo: u32,
        level: u32,
        cells: &[u32],
        start: Vec<u32>,
        entries: Vec<Entry>,
        entry_sides: Option<Vec<[u32; 2]>>,
        lump_area: Vec<f32>,
        lump_colour: Option<Vec<[f32; 3]>>,
        sides: SideTable,
        reduction: ReductionDesc,
    ) -> ImprovedLevel {
        let mut peak = 0.0f32;
        let mut max_entries = 0;
        for (s, range) in start.windows(2).enumerate() {
            let kept = &entries[range[0] as usize..range[1] as usize];
            let mut kept_area = 0.0f32;
            for e in kept {
                kept_area += e.area;
            }
            peak = peak.max(kept_area + reduction.c3 * lump_area[s]);
            max_entries = max_entries.max(kept.len() as u32);
        }
        ImprovedLevel {
            n,
            halo,
            level,
            index: SparseIndex::new(n, cells),
            start,
            entries,
            entry_sides,
            lump_area,
            lump_colour,
            sides,
            reduction,
            peak,
            max_entries,
        }
    }

    /// Bytes held in memory.
    pub fn bytes(&self) -> usize {
        self.index.bytes()
            + self.start.len() * 4
            + self.entries.len() * std::mem::size_of::<Entry>()
            + self.entry_sides.as_ref().map_or(0, |s| s.len() * 8)
            + self.lump_area.len() * 4
            + self.lump_colour.as_ref().map_or(0, |c| c.len() * 12)
            + self.sides.bytes()
    }

    /// Occupied voxels.
    pub fn voxels(&self) -> usize {
        self.index.slots()
    }

    /// Stored entries (distinct normals kept) over all voxels.
    pub fn entry_count(&self) -> usize {
        self.entries.len()
    }

    /// The entries and `S_a` of slot `s` (for tests and reports).
    pub fn voxel(&self, s: usize) -> (&[Entry], f32) {
        let r = self.start[s] as usize..self.start[s + 1] as usize;
        (&self.entries[r], self.lump_area[s])
    }

    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        self.index.maybe_occupied(g)
    }

    /// The largest density any voxel reaches along any direction (an upper bound:
    /// the kept area plus `C_3 S_a`).
    pub fn peak_density(&self) -> f32 {
        self.peak
    }

    /// Density (25) of slot `s` along unit `dir`.
    #[inline]
    fn slot_density(&self, s: usize, dir: Vec3) -> f32 {
        let r = self.start[s] as usize..self.start[s + 1] as usize;
        let mut d = self.reduction.c3 * self.lump_area[s];
        for e in &self.entries[r] {
            d += e.area * e.normal.dot(dir).abs();
        }
        d
    }

    /// The trilinear area-weighted tensor `sum S n n^T` of the kept entries around
    /// `g`, stored as `[xx, yy, zz, xy, xz, yz]` (see [`super::Texture::normal`]).
    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        let mut t = [0.0f32; 6];
        if !self.index.maybe_occupied(g) {
            return t;
        }
        for (s, w) in self.index.corners(g).occupied() {
            let r = self.start[s] as usize..self.start[s + 1] as usize;
            for e in &self.entries[r] {
                super::add_outer(&mut t, e.normal, w * e.area);
            }
        }
        t
    }

    /// Trilinear density (25) at grid point `g` along unit `dir`.
    #[inline]
    pub fn density(&self, g: Vec3, dir: Vec3) -> f32 {
        if !self.index.maybe_occupied(g) {
            return 0.0;
        }
        let c = self.index.corners(g);
        c.occupied()
            .map(|(s, w)| w * self.slot_density(s, dir))
            .sum()
    }

    /// Trilinear density (25) and shading (24) at `g`, seen from `to_eye`, lit from
    /// `to_light` (unit vectors in grid space).
    #[inline]
    pub fn lookup(
        &self,
        g: Vec3,
        to_eye: Vec3,
        to_light: Vec3,
        shading: &ShadingDesc,
    ) -> AnisoSample {
        let mut out = AnisoSample::default();
        if !self.index.maybe_occupied(g) {
            return out;
        }
        let e_dot_l = to_eye.dot(to_light);
        let snow = self.sides.sides[0];
        let c = self.index.corners(g);
        let red = &self.reduction;
        for (s, w) in c.occupied() {
            let r = self.start[s] as usize..self.start[s + 1] as usize;
            for (k, e) in self.entries[r.clone()].iter().enumerate() {
                let de = e.normal.dot(to_eye);
                let dl = e.normal.dot(to_light);
                out.density += w * e.area * de.abs();
                if de == 0.0 {
                    continue;
                }
                // The side facing the eye: front when N . to_eye > 0.
                let side = match &self.entry_sides {
                    Some(es) => {
                        let [f, b] = es[r.start + k];
                        &self.sides.sides[if de > 0.0 { f } else { b } as usize]
                    }
                    None => &snow,
                };
                let sign = de.signum();
                add_side(
                    &mut out,
                    w * e.area * de.abs(),
                    de.abs(),
                    dl * sign,
                    e_dot_l,
                    side,
                    shading,
                );
            }
            let s_a = self.lump_area[s];
            if s_a > 0.0 {
                let kd = self
                    .lump_colour
                    .as_ref()
                    .map_or(Vec3::ONE, |c| Vec3::from_array(c[s]))
                    * shading.c_diffuse;
                out.density += w * red.c3 * s_a;
                out.lit += kd * (w * red.c1 * red.c2 * s_a);
                out.ambient += kd * (w * red.c1 * s_a);
            }
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::CrystalKind;
    use crate::config::{Interpolation, Method, Storage};
    use crate::flake::{Material, Materials, Mesh, Polygon};

    pub(crate) fn texture_desc() -> TextureDesc {
        TextureDesc {
            method: Method::Improved,
            methods: vec![Method::Improved],
            orientations: vec![24],
            interpolation: Interpolation::Normalised,
            storage: Storage::Float,
            merge_angle_deg: 0.25,
            reduction: ReductionDesc {
                max_entries: vec![64],
                kept_fraction: 1.0,
                c1: 0.5,
                c2: 0.5,
                c3: 0.5,
            },
            resolution: 8,
            lod_bias: 0.0,
            step: 0.5,
            level: None,
            lod_blend: 0.0,
            calibration: crate::config::Calibration::None,
            memory_budget: 8 << 30,
        }
    }

    pub(crate) fn shading() -> ShadingDesc {
        ShadingDesc {
            c_iso: 0.0,
            c_diffuse: 1.0,
            c_specular: 0.0,
            phong_exponent: 10.0,
            gamma: 1.0,
            albedo: Vec3::ONE,
        }
    }

    fn square(z: f32, flip: bool) -> Polygon {
        let mut v = vec![
            Vec3::new(-0.3, -0.3, z),
            Vec3::new(0.3, -0.3, z),
            Vec3::new(0.3, 0.3, z),
            Vec3::new(-0.3, 0.3, z),
        ];
        if flip {
            v.reverse();
        }
        Polygon::new(v)
    }

    pub(super) fn proto(polygons: Vec<Polygon>, materials: Materials) -> Prototype {
        Prototype {
            kind: CrystalKind::Mesh,
            mesh: Mesh { polygons },
            size_mm: 1.0,
            materials,
        }
    }

    pub(super) const ONE_VOXEL: GridFrame = GridFrame {
        half_extent: 0.5,
        resolution: 1,
    };

    #[test]
    fn a_plate_is_dense_face_on_and_vanishes_edge_on() {
        let p = proto(vec![square(0.0, false)], Materials::snow());
        let t = ImprovedLevel::build(&p, ONE_VOXEL, 0, &texture_desc(), &shading());
        // Stored grid 3^3 (halo 1); the voxel centre is (1.5, 1.5, 1.5).
        let g = Vec3::splat(1.5);
        assert!((t.density(g, Vec3::Z) - 0.36).abs() < 1e-5);
        assert!(t.density(g, Vec3::X).abs() < 1e-6);
        let d = Vec3::new(1.0, 0.0, 1.0).normalize();
        assert!((t.density(g, d) - 0.36 * d.z).abs() < 1e-5);
    }

    #[test]
    fn each_side_shows_its_own_colour_and_the_area_counts_once() {
        let red_green = Material {
            front: Vec3::new(0.0, 1.0, 0.0),
            back: Vec3::new(1.0, 0.0, 0.0),
            specular: 0.0,
            phong_exponent: 1.0,
        };
        let materials = Materials {
            list: vec![red_green],
            of_polygon: vec![0],
        };
        let p = proto(vec![square(0.0, false)], materials);
        let t = ImprovedLevel::build(&p, ONE_VOXEL, 0, &texture_desc(), &shading());
        let g = Vec3::splat(1.5);
        let s = shading();
        let top = t.lookup(g, Vec3::Z, Vec3::Z, &s);
        let below = t.lookup(g, -Vec3::Z, -Vec3::Z, &s);
        assert!((top.density - 0.36).abs() < 1e-5 && (below.density - 0.36).abs() < 1e-5);
        assert!(top.lit.y > 0.3 && top.lit.x == 0.0, "{:?}", top.lit);
        assert!(below.lit.x > 0.3 && below.lit.y == 0.0, "{:?}", below.lit);
        // Lit from below, seen from above: the visible side gets no direct light.
        let dark = t.lookup(g, Vec3::Z, -Vec3::Z, &s);
        assert_eq!(dark.lit, Vec3::ZERO);
    }

    #[test]
    fn equal_normals_merge_and_flipped_ones_too() {
        let p = proto(
            vec![square(-0.2, false), square(0.1, true), square(0.2, false)],
            Materials::snow(),
        );
        let t = ImprovedLevel::build(&p, ONE_VOXEL, 0, &texture_desc(), &shading());
        assert_eq!(t.entry_count(), 1);
        let (e, s_a) = t.voxel(0);
        assert!((e[0].area - 3.0 * 0.36).abs() < 1e-5 && s_a == 0.0);
    }

    #[test]
    fn reduction_keeps_the_total_area() {
        let tilted = |a: f32| {
            let (s, c) = a.sin_cos();
            Polygon::new(vec![
                Vec3::new(-0.3 * c, -0.3, -0.3 * s),
                Vec3::new(0.3 * c, -0.3, 0.3 * s),
                Vec3::new(0.3 * c, 0.3, 0.3 * s),
            ])
        };
        let polys: Vec<Polygon> = (0..10).map(|i| tilted(0.1 * i as f32)).collect();
        let p = proto(polys, Materials::snow());
        let full = ImprovedLevel::build(&p, ONE_VOXEL, 0, &texture_desc(), &shading());
        let (e, _) = full.voxel(0);
        let total: f32 = e.iter().map(|e| e.area).sum();
        assert_eq!(e.len(), 10);
        for (max, frac) in [(3, 1.0), (64, 0.7), (64, 0.0), (0, 1.0)] {
            let mut d = texture_desc();
            d.reduction.max_entries = vec![max];
            d.reduction.kept_fraction = frac;
            let t = ImprovedLevel::build(&p, ONE_VOXEL, 0, &d, &shading());
            let (e, s_a) = t.voxel(0);
            let kept: f32 = e.iter().map(|e| e.area).sum();
            assert!((kept + s_a - total).abs() < 1e-5 * total);
            assert!(e.len() <= max as usize);
            if frac < 1.0 && max > 10 {
                let need = frac * total;
                let before: f32 = e[..e.len().saturating_sub(1)].iter().map(|e| e.area).sum();
                assert!(before < need || need == 0.0, "kept one too many");
                assert!(kept >= need, "kept too few");
            }
        }
    }
}

#[cfg(test)]
mod review_tests {
    use super::tests::{proto, shading, texture_desc, ONE_VOXEL};
    use super::*;
    use crate::flake::{Material, Materials, Polygon};

    fn tilted(angle_deg: f32, z: f32) -> Polygon {
        let (s, c) = angle_deg.to_radians().sin_cos();
        // A square in the plane whose normal is (0, -s, c).
        Polygon::new(vec![
            Vec3::new(-0.3, -0.3 * c, z - 0.3 * s),
            Vec3::new(0.3, -0.3 * c, z - 0.3 * s),
            Vec3::new(0.3, 0.3 * c, z + 0.3 * s),
            Vec3::new(-0.3, 0.3 * c, z + 0.3 * s),
        ])
    }

    #[test]
    fn normals_merge_within_the_angle_only_and_small_angles_are_not_rounded_away() {
        let p = proto(
            vec![tilted(0.0, -0.1), tilted(0.2, 0.1), tilted(0.01, 0.2)],
            Materials::snow(),
        );
        let entries = |angle: f32| {
            let mut d = texture_desc();
            d.merge_angle_deg = angle;
            ImprovedLevel::build(&p, ONE_VOXEL, 0, &d, &shading()).entry_count()
        };
        assert_eq!(entries(0.25), 1, "0.2 and 0.01 degrees apart: one entry");
        assert_eq!(entries(0.1), 2, "0.2 degrees apart stays apart at 0.1");
        assert_eq!(entries(0.005), 3, "0.01 degrees apart stays apart at 0.005");
    }

    #[test]
    fn many_distinct_normals_merge_alike_through_the_grid() {
        // 100 tilts one degree apart, each three times (once flipped): beyond the
        // scan's 32 entries the grid must find the same matches.
        let mut polys = Vec::new();
        for copy in 0..3 {
            for i in 0..100 {
                let mut p = tilted(i as f32 * 0.9 - 45.0, -0.2 + 0.15 * copy as f32);
                if copy == 1 {
                    p.verts.reverse();
                }
                polys.push(p);
            }
        }
        let mut d = texture_desc();
        d.reduction.max_entries = vec![1000];
        let t = ImprovedLevel::build(
            &proto(polys, Materials::snow()),
            ONE_VOXEL,
            0,
            &d,
            &shading(),
        );
        assert_eq!(t.entry_count(), 100);
        let (e, _) = t.voxel(0);
        let one = 0.36f32;
        assert!(e.iter().all(|e| (e.area - 3.0 * one).abs() < 1e-4), "{e:?}");
    }

    #[test]
    fn many_materials_keep_their_own_colours() {
        // 40,000 two-coloured materials (80,000 distinct sides): the last polygon's
        // sides must be its own, not a wrapped-around id's.
        let list: Vec<Material> = (0..40_000)
            .map(|i| Material {
                front: Vec3::new(0.0, 1.0, i as f32 * 1e-5),
                back: Vec3::new(1.0, 0.0, i as f32 * 1e-5),
                specular: 0.0,
                phong_exponent: 1.0,
            })
            .chain([Material {
                front: Vec3::new(0.0, 0.0, 1.0),
                back: Vec3::new(1.0, 1.0, 0.0),
                specular: 0.0,
                phong_exponent: 1.0,
            }])
            .collect();
        let materials = Materials {
            of_polygon: vec![40_000],
            list,
        };
        let p = proto(vec![tilted(0.0, 0.0)], materials);
        let t = ImprovedLevel::build(&p, ONE_VOXEL, 0, &texture_desc(), &shading());
        let g = Vec3::splat(1.5);
        let top = t.lookup(g, Vec3::Z, Vec3::Z, &shading()).lit;
        let below = t.lookup(g, -Vec3::Z, -Vec3::Z, &shading()).lit;
        assert!(
            (top / top.max_element() - Vec3::Z).length() < 1e-4,
            "{top:?}"
        );
        assert!(
            (below / below.max_element() - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-4,
            "{below:?}"
        );
    }
}
