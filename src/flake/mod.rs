//! Crystal meshes in flake space (millimetres, centred on the origin): dendritic
//! six-armed stars, hexagonal plates, and aggregates of several crystals that touch
//! (spec/method.md section 3, step 0). Every polygon is convex, planar and two-sided.
//!
//! TOML read (via `config`): `[snow]`, `[snow.dendrite]`, `[snow.plate]`, `[snow.aggregate]`.

use glam::Vec3;

use crate::config::CrystalKind;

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
}
