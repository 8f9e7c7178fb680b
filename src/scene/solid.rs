//! Solid primitives the procedural generator builds scenes from: yawed
//! boxes and upright cylinders (metres, world frame, +Z up). They mesh into
//! triangles and answer distance queries (start-pose clearance).

use glam::{Affine3A, Quat, Vec2, Vec3};

use super::mesh::{Aabb, TriangleMesh};

/// Segments around a cylinder.
const CYLINDER_SEGMENTS: u32 = 14;

/// A solid part of the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solid {
    /// Box rotated by `yaw_rad` about +Z through `center`.
    Box {
        center: Vec3,
        half: Vec3,
        yaw_rad: f32,
    },
    /// Upright cylinder standing on `base` (centre of its bottom disc).
    Cylinder {
        base: Vec3,
        radius: f32,
        height: f32,
    },
}

impl Solid {
    /// Axis-aligned box from its corners.
    pub fn aabb(min: Vec3, max: Vec3) -> Self {
        Solid::Box {
            center: 0.5 * (min + max),
            half: 0.5 * (max - min),
            yaw_rad: 0.0,
        }
    }

    /// The same solid after rotating by `yaw_rad` about +Z through the origin, then translating.
    pub fn placed(&self, yaw_rad: f32, offset: Vec3) -> Self {
        let rot = Quat::from_rotation_z(yaw_rad);
        match *self {
            Solid::Box {
                center,
                half,
                yaw_rad: y,
            } => Solid::Box {
                center: rot * center + offset,
                half,
                yaw_rad: y + yaw_rad,
            },
            Solid::Cylinder {
                base,
                radius,
                height,
            } => Solid::Cylinder {
                base: rot * base + offset,
                radius,
                height,
            },
        }
    }

    /// World-space bounds.
    pub fn bounds(&self) -> Aabb {
        match *self {
            Solid::Box {
                center,
                half,
                yaw_rad,
            } => {
                let (s, c) = yaw_rad.sin_cos();
                let ex = (c * half.x).abs() + (s * half.y).abs();
                let ey = (s * half.x).abs() + (c * half.y).abs();
                let e = Vec3::new(ex, ey, half.z);
                Aabb::new(center - e, center + e)
            }
            Solid::Cylinder {
                base,
                radius,
                height,
            } => Aabb::new(
                base - Vec3::new(radius, radius, 0.0),
                base + Vec3::new(radius, radius, height),
            ),
        }
    }

    /// Euclidean distance from `p` to the solid (0 inside).
    pub fn distance(&self, p: Vec3) -> f32 {
        match *self {
            Solid::Box {
                center,
                half,
                yaw_rad,
            } => {
                let local = Quat::from_rotation_z(-yaw_rad) * (p - center);
                (local.abs() - half).max(Vec3::ZERO).length()
            }
            Solid::Cylinder {
                base,
                radius,
                height,
            } => {
                let d = p - base;
                let radial = (Vec2::new(d.x, d.y).length() - radius).max(0.0);
                let vertical = (-d.z).max(d.z - height).max(0.0);
                Vec2::new(radial, vertical).length()
            }
        }
    }

    /// Appends this solid's closed triangle surface to `mesh`.
    pub fn mesh_into(&self, mesh: &mut TriangleMesh) {
        match *self {
            Solid::Box {
                center,
                half,
                yaw_rad,
            } => {
                let m = Affine3A::from_rotation_translation(Quat::from_rotation_z(yaw_rad), center);
                let base = mesh.positions.len() as u32;
                for i in 0..8u32 {
                    let s = Vec3::new(
                        if i & 1 == 0 { -1.0 } else { 1.0 },
                        if i & 2 == 0 { -1.0 } else { 1.0 },
                        if i & 4 == 0 { -1.0 } else { 1.0 },
                    );
                    mesh.positions.push(m.transform_point3(s * half));
                }
                // Outward-wound faces (-x, +x, -y, +y, -z, +z).
                const QUADS: [[u32; 4]; 6] = [
                    [0, 4, 6, 2],
                    [1, 3, 7, 5],
                    [0, 1, 5, 4],
                    [2, 6, 7, 3],
                    [0, 2, 3, 1],
                    [4, 5, 7, 6],
                ];
                for q in QUADS {
                    mesh.triangles.push([base + q[0], base + q[1], base + q[2]]);
                    mesh.triangles.push([base + q[0], base + q[2], base + q[3]]);
                }
            }
            Solid::Cylinder {
                base,
                radius,
                height,
            } => {
                let n = CYLINDER_SEGMENTS;
                let b = mesh.positions.len() as u32;
                for i in 0..n {
                    let a = std::f32::consts::TAU * i as f32 / n as f32;
                    let r = Vec3::new(a.cos() * radius, a.sin() * radius, 0.0);
                    mesh.positions.push(base + r);
                    mesh.positions.push(base + r + Vec3::Z * height);
                }
                let bottom = b + 2 * n;
                mesh.positions.push(base);
                mesh.positions.push(base + Vec3::Z * height);
                let top = bottom + 1;
                for i in 0..n {
                    let j = (i + 1) % n;
                    let (b0, t0, b1, t1) = (b + 2 * i, b + 2 * i + 1, b + 2 * j, b + 2 * j + 1);
                    mesh.triangles.push([b0, b1, t1]);
                    mesh.triangles.push([b0, t1, t0]);
                    mesh.triangles.push([bottom, b1, b0]);
                    mesh.triangles.push([top, t0, t1]);
                }
            }
        }
    }
}

/// Meshes a list of solids.
pub fn mesh_solids(solids: &[Solid]) -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    for s in solids {
        s.mesh_into(&mut mesh);
    }
    mesh
}

/// Smallest distance from `p` to any solid (∞ for none).
pub fn clearance(solids: &[Solid], p: Vec3) -> f32 {
    solids
        .iter()
        .map(|s| s.distance(p))
        .fold(f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_match_geometry() {
        let b = Solid::Box {
            center: Vec3::ZERO,
            half: Vec3::new(1.0, 0.5, 0.5),
            yaw_rad: std::f32::consts::FRAC_PI_2,
        };
        // Rotated by 90°: the long side now runs along y.
        assert!((b.distance(Vec3::new(0.0, 1.5, 0.0)) - 0.5).abs() < 1e-5);
        assert!((b.distance(Vec3::new(1.5, 0.0, 0.0)) - 1.0).abs() < 1e-5);
        assert_eq!(b.distance(Vec3::ZERO), 0.0);
        let c = Solid::Cylinder {
            base: Vec3::ZERO,
            radius: 0.5,
            height: 1.0,
        };
        assert!((c.distance(Vec3::new(1.5, 0.0, 0.5)) - 1.0).abs() < 1e-5);
        assert!((c.distance(Vec3::new(0.0, 0.0, 2.0)) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn meshes_are_closed_and_inside_bounds() {
        for s in [
            Solid::Box {
                center: Vec3::new(1.0, 2.0, 3.0),
                half: Vec3::new(0.3, 0.2, 0.1),
                yaw_rad: 0.4,
            },
            Solid::Cylinder {
                base: Vec3::ONE,
                radius: 0.2,
                height: 0.7,
            },
        ] {
            let mut m = TriangleMesh::default();
            s.mesh_into(&mut m);
            let b = s.bounds().expanded(1e-5);
            assert!(m.positions.iter().all(|p| b.contains(*p)));
            // Closed surface: every edge is shared by exactly two triangles.
            let mut edges = std::collections::HashMap::new();
            for t in &m.triangles {
                for k in 0..3 {
                    let (a, c) = (t[k], t[(k + 1) % 3]);
                    *edges.entry((a.min(c), a.max(c))).or_insert(0) += 1;
                }
            }
            assert!(edges.values().all(|&n| n == 2));
        }
    }
}
