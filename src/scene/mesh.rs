//! Triangle meshes in the scage world frame: metres, right-handed, +Z up.

use glam::{Affine3A, Vec3};
use rand::Rng;
use rand::SeedableRng;

use crate::error::{Error, Result};

/// Largest scene extent accepted, in metres. Indoor scenes are far smaller; a
/// larger extent almost always means the file is in millimetres or centimetres.
pub const MAX_EXTENT_M: f32 = 1000.0;
/// Smallest scene extent accepted, in metres.
pub const MIN_EXTENT_M: f32 = 0.05;

pub use crate::geom::Aabb;

/// An indexed triangle mesh. Positions in metres, world frame (+Z up).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Summary of a validated mesh.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshStats {
    pub vertices: usize,
    pub triangles: usize,
    /// Zero-area triangles removed by [`TriangleMesh::validated`].
    pub degenerate_removed: usize,
    pub bounds: Aabb,
    pub surface_area_m2: f64,
}

impl TriangleMesh {
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The three corners of triangle `i`.
    pub fn corners(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[i];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Bounds of the referenced vertices.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for t in &self.triangles {
            for &i in t {
                b.grow(self.positions[i as usize]);
            }
        }
        b
    }

    /// Appends `other`, offsetting its indices.
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }

    /// Applies `world_from_local` to every vertex.
    pub fn transform(&mut self, world_from_local: Affine3A) {
        for p in &mut self.positions {
            *p = world_from_local.transform_point3(*p);
        }
    }

    /// Area of each triangle, m².
    pub fn triangle_areas(&self) -> Vec<f32> {
        (0..self.triangles.len())
            .map(|i| {
                let [a, b, c] = self.corners(i);
                0.5 * (b - a).cross(c - a).length()
            })
            .collect()
    }

    /// Checks the mesh is usable as a scene and removes zero-area triangles.
    ///
    /// Errors (naming `origin`, usually the file path) for: non-finite
    /// vertices, out-of-range indices, no triangles left, and extents outside
    /// [`MIN_EXTENT_M`]..[`MAX_EXTENT_M`].
    pub fn validated(mut self, origin: &str) -> Result<(TriangleMesh, MeshStats)> {
        let n = self.positions.len();
        if let Some(t) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::mesh(
                origin,
                format!(
                    "triangle {t} references vertex {} but the mesh has only {n} vertices",
                    self.triangles[t].iter().max().unwrap()
                ),
            ));
        }
        if let Some(v) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::mesh(
                origin,
                format!(
                    "vertex {v} is not finite ({:?}); NaN/inf coordinates are not allowed",
                    self.positions[v]
                ),
            ));
        }
        let before = self.triangles.len();
        let areas = self.triangle_areas();
        let mut keep = areas.iter().map(|&a| a > 1e-12);
        self.triangles.retain(|_| keep.next().unwrap());
        let degenerate_removed = before - self.triangles.len();
        if self.triangles.is_empty() {
            return Err(Error::mesh(
                origin,
                if before == 0 {
                    "the mesh has no triangles".to_string()
                } else {
                    format!("all {before} triangles have zero area")
                },
            ));
        }
        let bounds = self.bounds();
        let extent = bounds.extent().max_element();
        if extent > MAX_EXTENT_M {
            return Err(Error::mesh(
                origin,
                format!(
                    "scene extent is {extent:.1} m, larger than {MAX_EXTENT_M} m; scage expects metres \
                     (use --scale 0.001 for millimetres or 0.01 for centimetres)"
                ),
            ));
        }
        if extent < MIN_EXTENT_M {
            return Err(Error::mesh(
                origin,
                format!(
                    "scene extent is {extent:.4} m, smaller than {MIN_EXTENT_M} m; scage expects metres \
                     (use --scale to convert)"
                ),
            ));
        }
        let surface_area_m2 = self.triangle_areas().iter().map(|&a| a as f64).sum();
        let stats = MeshStats {
            vertices: self.positions.len(),
            triangles: self.triangles.len(),
            degenerate_removed,
            bounds,
            surface_area_m2,
        };
        Ok((self, stats))
    }

    /// `n` points sampled uniformly by area on the surface, seeded.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Vec<Vec3> {
        let areas = self.triangle_areas();
        let mut cdf = Vec::with_capacity(areas.len());
        let mut total = 0.0f64;
        for a in &areas {
            total += *a as f64;
            cdf.push(total);
        }
        if total <= 0.0 {
            return Vec::new();
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let r = rng.random::<f64>() * total;
                let i = cdf.partition_point(|&c| c < r).min(areas.len() - 1);
                let [a, b, c] = self.corners(i);
                let (mut u, mut v) = (rng.random::<f32>(), rng.random::<f32>());
                if u + v > 1.0 {
                    u = 1.0 - u;
                    v = 1.0 - v;
                }
                a + u * (b - a) + v * (c - a)
            })
            .collect()
    }
}
