//! Crystal meshes in flake space (millimetres, centred on the origin): dendritic
//! six-armed stars, hexagonal plates, and aggregates of several crystals that touch
//! (docs/method.md §3, step 0). Every polygon is convex, planar and two-sided.
//!
//! This file owns the polygon and mesh types, the prototype generator (which kind
//! each prototype is, how large, which random stream builds it) and the check of
//! user-supplied meshes. The shapes live in `dendrite.rs`, `plate.rs` and
//! `aggregate.rs`. All lengths are millimetres.
//!
//! TOML read (via `config`): `[snow]`, `[snow.dendrite]`, `[snow.plate]`, `[snow.aggregate]`:
//!
//! ```toml
//! [snow]
//! prototypes = 8
//! size_mm = [2.0, 6.0]   # tip-to-tip diameter of one crystal, min and max
//!
//! [snow.mix]             # relative weights of the prototype kinds
//! dendrite = 0.4
//! plate = 0.2
//! aggregate = 0.4
//! ```

mod aggregate;
mod dendrite;
pub mod helix;
pub mod obj;
pub mod obj_write;
mod plate;

use glam::Vec3;
use rand::Rng;
use rayon::prelude::*;

use crate::config::{CrystalKind, SnowDesc};
use crate::math::{rng, Bounds, Stream};

pub use aggregate::aggregate;
pub use dendrite::dendrite;
pub use plate::plate;

/// A convex planar polygon, vertices in order (counter-clockwise seen from the side
/// its `normal()` points to). Two-sided: both faces reflect.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub verts: Vec<Vec3>,
}

impl Polygon {
    pub fn new(verts: Vec<Vec3>) -> Self {
        Polygon { verts }
    }

    /// Area vector (Newell's method): direction = normal, length = area.
    pub fn area_vector(&self) -> Vec3 {
        let mut a = Vec3::ZERO;
        let n = self.verts.len();
        if n < 3 {
            return a;
        }
        let o = self.verts[0];
        for i in 1..n - 1 {
            a += (self.verts[i] - o).cross(self.verts[i + 1] - o);
        }
        a * 0.5
    }

    pub fn area(&self) -> f32 {
        self.area_vector().length()
    }

    /// Unit normal, or zero for a degenerate polygon.
    pub fn normal(&self) -> Vec3 {
        self.area_vector().normalize_or_zero()
    }
}

/// A polygon soup in flake space, millimetres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub polygons: Vec<Polygon>,
}

impl Mesh {
    pub fn area(&self) -> f32 {
        self.polygons.iter().map(Polygon::area).sum()
    }

    pub fn vertex_count(&self) -> usize {
        self.polygons.iter().map(|p| p.verts.len()).sum()
    }

    /// Largest distance of any vertex from the origin, millimetres.
    pub fn radius(&self) -> f32 {
        self.polygons
            .iter()
            .flat_map(|p| p.verts.iter())
            .map(|v| v.length())
            .fold(0.0, f32::max)
    }
}

/// One prototype flake: a mesh that many falling flakes instance.
#[derive(Debug, Clone)]
pub struct Prototype {
    pub kind: CrystalKind,
    pub mesh: Mesh,
    /// Largest dimension of the flake (twice `mesh.radius()`), millimetres; drives
    /// the terminal fall velocity.
    pub size_mm: f32,
    /// The polygons' two-sided materials (snow for generated crystals).
    pub materials: Materials,
}

/// A two-sided material: each side's diffuse colour (linear RGB, `Kd`), and the
/// specular coefficient and Phong exponent of both sides. The front is the side the
/// polygon's normal points to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub front: Vec3,
    pub back: Vec3,
    pub specular: f32,
    pub phong_exponent: f32,
}

impl Material {
    /// Snow: white on both sides; its shading takes `[shading]`'s coefficients.
    pub const SNOW: Material = Material {
        front: Vec3::ONE,
        back: Vec3::ONE,
        specular: 1.0,
        phong_exponent: 1.0,
    };
}

/// Materials of a mesh's polygons: a list and each polygon's index into it. Empty
/// means every polygon is [`Material::SNOW`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Materials {
    pub list: Vec<Material>,
    /// One entry per polygon (empty when `list` is).
    pub of_polygon: Vec<u32>,
}

impl Materials {
    /// Every polygon snow.
    pub fn snow() -> Materials {
        Materials::default()
    }

    /// Whether every polygon is snow (no colour to store).
    pub fn is_snow(&self) -> bool {
        self.list.iter().all(|m| *m == Material::SNOW)
    }

    /// The material of polygon `i`.
    pub fn of(&self, i: usize) -> &Material {
        self.of_polygon
            .get(i)
            .and_then(|&m| self.list.get(m as usize))
            .unwrap_or(&Material::SNOW)
    }
}

/// Bounding-box centre of `mesh` moved to the origin (every generated mesh ends so).
pub fn recentre(mesh: &mut Mesh) {
    let bounds = Bounds::from_points(mesh.polygons.iter().flat_map(|p| p.verts.iter().copied()));
    if bounds.is_empty() {
        return;
    }
    let centre = bounds.center();
    for v in mesh.polygons.iter_mut().flat_map(|p| p.verts.iter_mut()) {
        *v -= centre;
    }
}

/// All prototypes of a scene, deterministic in (snow, seed); index i uses streams keyed by i only.
pub fn generate_prototypes(snow: &SnowDesc, seed: u64) -> Vec<Prototype> {
    (0..snow.prototypes)
        .into_par_iter()
        .map(|i| generate_prototype(snow, seed, i))
        .collect()
}

/// One prototype (what generate_prototypes returns at index `index`).
///
/// Streams: `Stream::Prototype` keyed by `index` draws the kind and the crystal radius;
/// `Stream::Crystal` (dendrite, plate) or `Stream::Aggregate` (aggregate) keyed by
/// `index` draws the shape.
pub fn generate_prototype(snow: &SnowDesc, seed: u64, index: u32) -> Prototype {
    let id = [u64::from(index)];
    let mut choice = rng(seed, Stream::Prototype, &id);
    let kind = pick_kind(snow, &mut choice);
    let radius = crystal_radius(snow, &mut choice);
    let mesh = match kind {
        CrystalKind::Dendrite => {
            dendrite(&snow.dendrite, radius, &mut rng(seed, Stream::Crystal, &id))
        }
        CrystalKind::Plate => plate(&snow.plate, radius, &mut rng(seed, Stream::Crystal, &id)),
        // `pick_kind` never picks `Mesh` (placed meshes come from files).
        CrystalKind::Aggregate | CrystalKind::Mesh => {
            aggregate(snow, &mut rng(seed, Stream::Aggregate, &id))
        }
    };
    let size_mm = 2.0 * mesh.radius();
    Prototype {
        kind,
        mesh,
        size_mm,
        materials: Materials::snow(),
    }
}

/// The kind of one prototype, drawn from the mix weights (normalised here). Weights
/// that are all zero or not finite (never, after validation) give a dendrite.
pub(crate) fn pick_kind(snow: &SnowDesc, rng: &mut impl Rng) -> CrystalKind {
    let weights = [
        (CrystalKind::Dendrite, snow.mix_dendrite),
        (CrystalKind::Plate, snow.mix_plate),
        (CrystalKind::Aggregate, snow.mix_aggregate),
    ]
    .map(|(k, w)| (k, if w.is_finite() { w.max(0.0) } else { 0.0 }));
    let total: f32 = weights.iter().map(|(_, w)| w).sum();
    let u = rng.random::<f32>() * total;
    if total.is_nan() || total <= 0.0 {
        return CrystalKind::Dendrite;
    }
    let mut acc = 0.0;
    let mut last = CrystalKind::Dendrite;
    for (kind, w) in weights {
        if w <= 0.0 {
            continue;
        }
        acc += w;
        last = kind;
        if u < acc {
            return kind;
        }
    }
    last
}

/// One crystal's radius (half its tip-to-tip diameter), uniform in `size_mm / 2`.
pub(crate) fn crystal_radius(snow: &SnowDesc, rng: &mut impl Rng) -> f32 {
    uniform_f32(rng, 0.5 * snow.size_mm.0, 0.5 * snow.size_mm.1)
}

/// Uniform in `[min(a, b), max(a, b)]`, never panicking on an empty or reversed range.
pub(crate) fn uniform_f32(rng: &mut impl Rng, a: f32, b: f32) -> f32 {
    let (lo, hi) = (a.min(b), a.max(b));
    lo + (hi - lo) * rng.random::<f32>()
}

/// Uniform in the inclusive range between `a` and `b`, in either order.
pub(crate) fn uniform_u32(rng: &mut impl Rng, a: u32, b: u32) -> u32 {
    rng.random_range(a.min(b)..=a.max(b))
}

/// `x` if finite, else `fallback` (guards the generators against a stray NaN).
pub(crate) fn finite_or(x: f32, fallback: f32) -> f32 {
    if x.is_finite() {
        x
    } else {
        fallback
    }
}

/// Largest distance of a vertex from its polygon's plane, relative to the polygon's
/// extent (largest vertex distance from the centroid), that still counts as planar.
pub const PLANAR_TOLERANCE: f32 = 1e-3;

/// Largest backward turn at a vertex (sine of the angle) that still counts as convex,
/// so that nearly collinear vertices from rounding pass.
pub const CONVEX_TOLERANCE: f32 = 1e-4;

/// Checks a mesh a user could supply: every vertex finite, every polygon planar (within a tolerance) and convex, with >= 3 vertices; returns a message naming the first bad polygon index and what is wrong.
///
/// Planar: every vertex within `PLANAR_TOLERANCE` times the polygon's extent of the
/// plane through its centroid with its Newell normal. Convex: no vertex turns backward
/// by more than `CONVEX_TOLERANCE`, and the boundary winds around exactly once (this
/// rejects self-intersecting stars). Polygons with repeated consecutive vertices or
/// zero area are rejected too. An empty mesh is an error.
pub fn validate_mesh(mesh: &Mesh) -> Result<(), String> {
    if mesh.polygons.is_empty() {
        return Err("mesh has no polygons".to_string());
    }
    for (i, polygon) in mesh.polygons.iter().enumerate() {
        validate_polygon(polygon).map_err(|e| format!("polygon {i}: {e}"))?;
    }
    Ok(())
}

/// What is wrong with one polygon, if anything (see `validate_mesh`).
fn validate_polygon(polygon: &Polygon) -> Result<(), String> {
    let verts = &polygon.verts;
    let n = verts.len();
    // Step 1: enough vertices, all finite.
    if n < 3 {
        return Err(format!("has {n} vertices, a polygon needs at least 3"));
    }
    if let Some((j, v)) = verts.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("vertex {j} is not finite ({v})"));
    }
    // Step 2: not degenerate.
    let centroid = verts.iter().copied().sum::<Vec3>() / n as f32;
    let extent = verts
        .iter()
        .map(|v| (*v - centroid).length())
        .fold(0.0, f32::max);
    if !extent.is_finite() {
        return Err("has coordinates too large to handle".to_string());
    }
    for j in 0..n {
        let next = (j + 1) % n;
        if (verts[next] - verts[j]).length() <= 1e-6 * extent {
            return Err(format!("vertices {j} and {next} coincide"));
        }
    }
    let area_vector = polygon.area_vector();
    let area = area_vector.length();
    if !(area.is_finite() && area > 1e-6 * extent * extent) {
        return Err("has zero area (its vertices lie on one line)".to_string());
    }
    let normal = area_vector / area;
    // Step 3: planar.
    let tolerance = PLANAR_TOLERANCE * extent;
    for (j, v) in verts.iter().enumerate() {
        let off = normal.dot(*v - centroid);
        if off.abs() > tolerance {
            return Err(format!(
                "is not planar: vertex {j} is {:.3e} mm off the polygon's plane (tolerance {tolerance:.3e} mm)",
                off.abs()
            ));
        }
    }
    // Step 4: convex, winding once.
    let mut winding = 0.0f64;
    for j in 0..n {
        let e0 = verts[j] - verts[(j + n - 1) % n];
        let e1 = verts[(j + 1) % n] - verts[j];
        let sin = normal.dot(e0.cross(e1));
        let cos = e0.dot(e1);
        if sin < -CONVEX_TOLERANCE * e0.length() * e1.length() {
            return Err(format!(
                "is not convex: its boundary turns backward at vertex {j}"
            ));
        }
        winding += f64::from(sin.atan2(cos));
    }
    if (winding - std::f64::consts::TAU).abs() > 1e-2 {
        return Err(format!(
            "is not convex: its boundary winds {:.2} times around it (self-intersecting)",
            winding / std::f64::consts::TAU
        ));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The configuration defaults, with more prototypes and aggregates of up to 8
    /// crystals.
    pub(crate) fn snow() -> SnowDesc {
        let text = "[snow]\nprototypes = 24\n[snow.aggregate]\ncrystals = [2, 8]";
        match crate::config::parse(text, std::path::Path::new("test.toml")) {
            Ok(desc) => desc.snow,
            Err(e) => panic!("{e}"),
        }
    }

    fn with_mix(d: f32, p: f32, a: f32) -> SnowDesc {
        SnowDesc {
            mix_dendrite: d,
            mix_plate: p,
            mix_aggregate: a,
            ..snow()
        }
    }

    /// What every generated mesh must satisfy: valid, positive areas, recentred.
    pub(crate) fn check_mesh(mesh: &Mesh) {
        assert_eq!(validate_mesh(mesh), Ok(()));
        for (i, p) in mesh.polygons.iter().enumerate() {
            assert!(p.area() > 0.0, "polygon {i} has no area");
        }
        let bounds = Bounds::from_points(mesh.polygons.iter().flat_map(|p| p.verts.clone()));
        let r = mesh.radius();
        assert!(r > 0.0 && r.is_finite());
        assert!(
            bounds.center().length() <= 1e-5 * r,
            "not recentred: {bounds:?}"
        );
    }

    #[test]
    fn prototypes_are_deterministic_per_index() {
        let snow = snow();
        let all = generate_prototypes(&snow, 11);
        assert_eq!(all.len(), snow.prototypes as usize);
        for (i, p) in all.iter().enumerate() {
            let again = generate_prototype(&snow, 11, i as u32);
            assert_eq!(p.kind, again.kind);
            assert_eq!(p.mesh, again.mesh, "prototype {i} differs between runs");
        }
        for i in 1..all.len() {
            assert_ne!(
                all[i - 1].mesh,
                all[i].mesh,
                "prototypes {} and {i} equal",
                i - 1
            );
        }
        let other_seed = generate_prototype(&snow, 12, 0);
        assert_ne!(other_seed.mesh, all[0].mesh);
    }

    #[test]
    fn every_prototype_is_valid_recentred_and_sized() {
        for kinds in [
            (1.0, 0.0, 0.0),
            (0.0, 1.0, 0.0),
            (0.0, 0.0, 1.0),
            (0.4, 0.2, 0.4),
        ] {
            let snow = with_mix(kinds.0, kinds.1, kinds.2);
            for p in generate_prototypes(&snow, 3) {
                check_mesh(&p.mesh);
                assert_eq!(p.size_mm, 2.0 * p.mesh.radius());
                if p.kind != CrystalKind::Aggregate {
                    // Tip-to-tip diameter in the crystal's plane.
                    let d = 2.0
                        * p.mesh
                            .polygons
                            .iter()
                            .flat_map(|q| q.verts.iter())
                            .map(|v| v.truncate().length())
                            .fold(0.0, f32::max);
                    assert!(
                        d >= snow.size_mm.0 * 0.9999 && d <= snow.size_mm.1 * 1.0001,
                        "{:?} of diameter {d} mm outside {:?}",
                        p.kind,
                        snow.size_mm
                    );
                } else {
                    assert!(p.size_mm >= snow.size_mm.0);
                }
            }
        }
    }

    #[test]
    fn kind_mix_is_respected() {
        for (mix, kind) in [
            ((1.0, 0.0, 0.0), CrystalKind::Dendrite),
            ((0.0, 1.0, 0.0), CrystalKind::Plate),
            ((0.0, 0.0, 1.0), CrystalKind::Aggregate),
        ] {
            let snow = SnowDesc {
                prototypes: 40,
                ..with_mix(mix.0, mix.1, mix.2)
            };
            assert!(generate_prototypes(&snow, 5).iter().all(|p| p.kind == kind));
        }
        // Weights 1:1:2 over many prototypes, drawn from their own streams.
        let snow = with_mix(1.0, 1.0, 2.0);
        let n = 8000;
        let mut counts = [0usize; 3];
        for i in 0..n {
            let kind = pick_kind(&snow, &mut rng(9, Stream::Prototype, &[i]));
            counts[kind as usize] += 1;
        }
        for (count, expected) in counts.iter().zip([0.25, 0.25, 0.5]) {
            let f = *count as f64 / n as f64;
            // About 4 standard deviations.
            assert!((f - expected).abs() < 0.025, "{counts:?}");
        }
    }

    fn square(z_of_last: f32) -> Polygon {
        Polygon::new(vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, z_of_last),
        ])
    }

    fn rejected(bad: Polygon) -> String {
        let mesh = Mesh {
            polygons: vec![square(0.0), bad, square(f32::NAN)],
        };
        match validate_mesh(&mesh) {
            Ok(()) => panic!("accepted {mesh:?}"),
            Err(e) => {
                assert!(e.starts_with("polygon 1:"), "{e}");
                e
            }
        }
    }

    #[test]
    fn validate_mesh_accepts_good_meshes() {
        assert_eq!(
            validate_mesh(&Mesh {
                polygons: vec![square(0.0)]
            }),
            Ok(())
        );
        // Collinear midpoint and a tiny rounding error are fine.
        let mut p = square(1e-6);
        p.verts.insert(1, Vec3::new(0.5, 0.0, 0.0));
        assert_eq!(
            validate_mesh(&Mesh {
                polygons: vec![p.clone(), p]
            }),
            Ok(())
        );
    }

    #[test]
    fn validate_mesh_rejects_bad_polygons() {
        assert!(rejected(square(f32::NAN)).contains("not finite"));
        assert!(rejected(square(f32::INFINITY)).contains("not finite"));
        assert!(rejected(square(0.1)).contains("not planar"));
        let dart = Polygon::new(vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(0.5, 1.0, 0.0),
        ]);
        assert!(rejected(dart).contains("not convex"));
        let star = Polygon::new(
            (0..5)
                .map(|k| {
                    let a = (144.0 * k as f32).to_radians();
                    Vec3::new(a.cos(), a.sin(), 0.0)
                })
                .collect(),
        );
        assert!(rejected(star).contains("not convex"));
        let two = Polygon::new(vec![Vec3::ZERO, Vec3::X]);
        assert!(rejected(two).contains("2 vertices"));
        let line = Polygon::new(vec![Vec3::ZERO, Vec3::X, 2.0 * Vec3::X]);
        assert!(rejected(line).contains("zero area"));
        let repeated = Polygon::new(vec![Vec3::ZERO, Vec3::X, Vec3::X, Vec3::Y]);
        assert!(rejected(repeated).contains("coincide"));
        assert!(validate_mesh(&Mesh::default()).is_err());
    }
}
