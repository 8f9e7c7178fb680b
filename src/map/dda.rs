//! Exact integer 3D DDA between two fixed-point points: the CPU twin of
//! `shaders/shared/dda.wgsl` (keep in sync). Visits every voxel the segment
//! passes through, start to end, ties going to the lower axis.

use glam::{IVec3, UVec3};

use super::voxel::FIXED_PER_VOXEL;

/// Walker state; `v` is the current voxel.
///
/// The kernel's step compares the next boundary crossings of two axes by
/// cross-multiplying (`nb.y · ad.x < nb.x · ad.y`). Here every axis' next
/// crossing is kept as one integer `t_i = nb_i · Π_{j≠i} max(ad_j, 1)`,
/// the crossing's parameter along the segment scaled by a positive
/// constant common to all axes, so the same comparisons are plain `<`
/// between the `t`s and a step is one add: the same voxels in the same
/// order, ties to the lower axis (a test checks it against the kernel's
/// formulation). An axis with no voxels left holds `u64::MAX`. The fields
/// are scalars, not arrays indexed by axis, so that a walk's state stays
/// in registers.
#[derive(Clone, Copy, Debug)]
pub struct Dda {
    pub v: IVec3,
    step: IVec3,
    tx: u64,
    ty: u64,
    tz: u64,
    /// What `t_i` grows by per voxel crossed along axis `i`.
    dtx: u64,
    dty: u64,
    dtz: u64,
    left: UVec3,
}

impl Dda {
    pub fn new(qa: IVec3, qb: IVec3) -> Self {
        let v = qa >> 4_i32;
        let ve = qb >> 4_i32;
        let d = qb - qa;
        let lower = v * FIXED_PER_VOXEL;
        let pick = |i: usize| {
            if d[i] >= 0 {
                (1, (lower[i] + FIXED_PER_VOXEL - qa[i]) as u64)
            } else {
                (-1, (qa[i] - lower[i]) as u64)
            }
        };
        let (s0, n0) = pick(0);
        let (s1, n1) = pick(1);
        let (s2, n2) = pick(2);
        let ad = d.abs().as_uvec3();
        let (ax, ay, az) = (ad.x.max(1) as u64, ad.y.max(1) as u64, ad.z.max(1) as u64);
        let (sx, sy, sz) = (ay * az, ax * az, ax * ay);
        let left = (ve - v).abs().as_uvec3();
        let first = |l: u32, n: u64, s: u64| if l > 0 { n * s } else { u64::MAX };
        let per_voxel = FIXED_PER_VOXEL as u64;
        Self {
            v,
            step: IVec3::new(s0, s1, s2),
            tx: first(left.x, n0, sx),
            ty: first(left.y, n1, sy),
            tz: first(left.z, n2, sz),
            dtx: sx * per_voxel,
            dty: sy * per_voxel,
            dtz: sz * per_voxel,
            left,
        }
    }

    pub fn done(&self) -> bool {
        self.left == UVec3::ZERO
    }

    /// Number of voxels still to visit after the current one.
    pub fn remaining(&self) -> u32 {
        self.left.x + self.left.y + self.left.z
    }

    /// Advances to the next voxel (only when `!done()`): along the axis whose
    /// next boundary comes first, ties to the lower axis, as `dda_step` in
    /// dda.wgsl.
    #[inline]
    pub fn step(&mut self) {
        let y_first = self.ty < self.tx;
        let first = if y_first { self.ty } else { self.tx };
        if self.tz < first {
            self.v.z += self.step.z;
            self.left.z -= 1;
            self.tz = if self.left.z == 0 {
                u64::MAX
            } else {
                self.tz + self.dtz
            };
        } else if y_first {
            self.v.y += self.step.y;
            self.left.y -= 1;
            self.ty = if self.left.y == 0 {
                u64::MAX
            } else {
                self.ty + self.dty
            };
        } else {
            self.v.x += self.step.x;
            self.left.x -= 1;
            self.tx = if self.left.x == 0 {
                u64::MAX
            } else {
                self.tx + self.dtx
            };
        }
    }
}

/// All voxels from `qa`'s to `qb`'s, in order.
pub fn voxels_between(qa: IVec3, qb: IVec3) -> Vec<IVec3> {
    let mut d = Dda::new(qa, qb);
    let mut out = vec![d.v];
    while !d.done() {
        d.step();
        out.push(d.v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every consecutive pair is face-adjacent and the walk ends in the end voxel.
    #[test]
    fn walks_are_six_connected_and_end_at_the_end_voxel() {
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as i32 % 2000) - 1000
        };
        for _ in 0..500 {
            let qa = IVec3::new(rnd(), rnd(), rnd());
            let qb = IVec3::new(rnd(), rnd(), rnd());
            let vs = voxels_between(qa, qb);
            assert_eq!(*vs.first().unwrap(), qa >> 4_i32);
            assert_eq!(*vs.last().unwrap(), qb >> 4_i32);
            for w in vs.windows(2) {
                assert_eq!((w[1] - w[0]).abs().element_sum(), 1);
            }
            let expected = ((qb >> 4_i32) - (qa >> 4_i32)).abs().element_sum() as usize + 1;
            assert_eq!(vs.len(), expected);
        }
    }

    /// The kernel's formulation of a step (`dda_step` in dda.wgsl):
    /// cross-multiplied boundary distances, ties to the lower axis.
    fn kernel_walk(qa: IVec3, qb: IVec3) -> Vec<IVec3> {
        let mut v = qa >> 4_i32;
        let ve = qb >> 4_i32;
        let d = qb - qa;
        let lower = v * FIXED_PER_VOXEL;
        let mut step = IVec3::ZERO;
        let mut nb = UVec3::ZERO;
        for i in 0..3 {
            (step[i], nb[i]) = if d[i] >= 0 {
                (1, (lower[i] + FIXED_PER_VOXEL - qa[i]) as u32)
            } else {
                (-1, (qa[i] - lower[i]) as u32)
            };
        }
        let ad = d.abs().as_uvec3();
        let mut left = (ve - v).abs().as_uvec3();
        let mut out = vec![v];
        while left != UVec3::ZERO {
            let can = left.cmpgt(UVec3::ZERO);
            let (cx, cy, cz) = (can.test(0), can.test(1), can.test(2));
            let y_first = cy && (!cx || nb.y.wrapping_mul(ad.x) < nb.x.wrapping_mul(ad.y));
            let (n1, d1) = if y_first { (nb.y, ad.y) } else { (nb.x, ad.x) };
            let z_first = cz && (!(cx || cy) || nb.z.wrapping_mul(d1) < n1.wrapping_mul(ad.z));
            let axis = if z_first {
                2
            } else if y_first {
                1
            } else {
                0
            };
            v[axis] += step[axis];
            nb[axis] += FIXED_PER_VOXEL as u32;
            left[axis] -= 1;
            out.push(v);
        }
        out
    }

    /// The walker visits exactly the kernel's voxels in the kernel's order,
    /// including ties (segments on voxel corners and faces, axis-aligned and
    /// diagonal ones, and long 5 m rays).
    #[test]
    fn walks_the_kernels_voxels_in_the_kernels_order() {
        let mut state = 987654321u64;
        let mut rnd = |m: i32| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as i32 % (2 * m + 1)) - m
        };
        for k in 0..20_000 {
            // Every fourth segment on the 16-unit lattice (corner ties),
            // every fourth axis- or diagonal-aligned, the rest at random,
            // up to 1600 units (5 m at 5 cm) along each axis.
            let mut qa = IVec3::new(rnd(1600), rnd(1600), rnd(1600));
            let mut qb = qa + IVec3::new(rnd(1600), rnd(1600), rnd(1600));
            match k % 4 {
                0 => {
                    qa = (qa >> 4_i32) * 16;
                    qb = (qb >> 4_i32) * 16;
                }
                1 => {
                    let s = rnd(100);
                    qb = qa + IVec3::new(s, s * (k % 3 - 1), 0) * 16;
                }
                _ => {}
            }
            assert_eq!(voxels_between(qa, qb), kernel_walk(qa, qb), "{qa} -> {qb}");
        }
    }

    /// The visited voxels are those a finely sampled segment passes through.
    #[test]
    fn visits_the_voxels_the_segment_crosses() {
        let qa = IVec3::new(3, 5, 7);
        let qb = IVec3::new(200, 90, -40);
        let vs = voxels_between(qa, qb);
        for k in 0..=10_000 {
            let t = k as f64 / 10_000.0;
            let p = qa.as_dvec3() + (qb - qa).as_dvec3() * t;
            let v = (p / 16.0).floor().as_ivec3();
            assert!(vs.contains(&v), "sample {p} in voxel {v} not visited");
        }
    }
}
