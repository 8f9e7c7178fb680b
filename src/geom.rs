//! Geometry shared by every stage: axis-aligned boxes in the world frame
//! (metres, +Z up). A leaf: it uses nothing else of the crate.

use glam::{IVec3, Vec3};

/// The six face neighbours of a voxel (grid offsets).
pub const FACE_NEIGHBOURS: [IVec3; 6] = [
    IVec3::X,
    IVec3::NEG_X,
    IVec3::Y,
    IVec3::NEG_Y,
    IVec3::Z,
    IVec3::NEG_Z,
];

/// `v.floor().as_ivec3()`, component by component, for every input (NaN
/// → 0, saturating beyond `i32`), without the libm `floorf` call that
/// `f32::floor` becomes on baseline x86-64 (no SSE4.1 `roundss`): in an
/// episode's set-up (the ground truth's voxel sort, the Chamfer index) that
/// call was a tenth of the CPU time (`perf record` of a one-step episode).
#[inline]
pub fn floor_ivec3(v: Vec3) -> IVec3 {
    IVec3::new(floor_i32(v.x), floor_i32(v.y), floor_i32(v.z))
}

/// `x.floor() as i32` without a libm call: truncate, then step down when
/// truncation rounded up (negative non-integers). Exact for every f32:
/// below 2²⁴ the truncated value converts back exactly, above it every f32
/// is an integer.
#[inline]
pub fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t.saturating_sub(((t as f32) > x) as i32)
}

/// Axis-aligned box, metres.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf); growing it with a point gives that point.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn new(min: Vec3, max: Vec3) -> Self {
        Self { min, max }
    }

    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb::new(self.min.min(other.min), self.max.max(other.max))
    }

    pub fn extent(&self) -> Vec3 {
        (self.max - self.min).max(Vec3::ZERO)
    }

    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Euclidean distance from `p` to the box (0 inside).
    pub fn distance(&self, p: Vec3) -> f32 {
        (self.min - p).max(p - self.max).max(Vec3::ZERO).length()
    }

    /// How far along `origin + t · dir` the ray leaves the box, in units of
    /// `dir`'s length (0 when `origin` is outside; an axis the ray does not
    /// move along never ends it).
    pub fn exit_distance(&self, origin: Vec3, dir: Vec3) -> f32 {
        if !self.contains(origin) {
            return 0.0;
        }
        let mut t = f32::INFINITY;
        for i in 0..3 {
            if dir[i] > 0.0 {
                t = t.min((self.max[i] - origin[i]) / dir[i]);
            } else if dir[i] < 0.0 {
                t = t.min((self.min[i] - origin[i]) / dir[i]);
            }
        }
        t
    }

    pub fn expanded(&self, margin: f32) -> Aabb {
        Aabb::new(
            self.min - Vec3::splat(margin),
            self.max + Vec3::splat(margin),
        )
    }
}

/// `n` unit directions spread evenly over the sphere (a Fibonacci lattice:
/// equal-area bands in z, golden-angle steps in azimuth).
pub fn sphere_directions(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f32;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_leaves_a_box_through_the_nearest_face_ahead() {
        let b = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 2.0, 1.0));
        let o = Vec3::new(1.0, 1.0, 0.5);
        assert_eq!(b.exit_distance(o, Vec3::X), 3.0);
        assert_eq!(b.exit_distance(o, -Vec3::X), 1.0);
        assert_eq!(b.exit_distance(o, Vec3::new(0.0, 0.0, -2.0)), 0.25);
        // Diagonal: y runs out (1 m) before x (3 m).
        let d = Vec3::new(1.0, 1.0, 0.0).normalize();
        assert!((b.exit_distance(o, d) - 2f32.sqrt()).abs() < 1e-6);
        assert_eq!(b.exit_distance(Vec3::splat(-1.0), Vec3::X), 0.0);
    }

    #[test]
    fn floor_i32_equals_f32_floor_everywhere_that_matters() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.0e-30,
            16_777_215.5,
            -16_777_215.5,
            16_777_217.0,
            2_147_483_520.0,
            -2_147_483_648.0,
            -2_147_483_904.0,
            3.0e9,
            -3.0e9,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
        ];
        // Every bit pattern step of a sweep over the f32 range, both signs.
        let mut bits = 0u32;
        while let Some(next) = bits.checked_add(0x0001_0203) {
            xs.push(f32::from_bits(bits));
            bits = next;
        }
        for x in xs {
            assert_eq!(
                floor_i32(x),
                x.floor() as i32,
                "x = {x:e} ({:#x})",
                x.to_bits()
            );
        }
        let v = Vec3::new(-0.05, 0.049_999, -7.5);
        assert_eq!(floor_ivec3(v / 0.05), (v / 0.05).floor().as_ivec3());
    }
}
