//! Exact integer 3D DDA between two fixed-point points: the CPU twin of
//! `shaders/shared/dda.wgsl` (keep in sync). Visits every voxel the segment
//! passes through, start to end, ties going to the lower axis.

use glam::{IVec3, UVec3};

use super::voxel::FIXED_PER_VOXEL;

/// Walker state; `v` is the current voxel.
#[derive(Clone, Copy, Debug)]
pub struct Dda {
    pub v: IVec3,
    step: IVec3,
    ad: UVec3,
    nb: UVec3,
    pub left: UVec3,
}

impl Dda {
    pub fn new(qa: IVec3, qb: IVec3) -> Self {
        let v = qa >> 4_i32;
        let ve = qb >> 4_i32;
        let d = qb - qa;
        let lower = v * FIXED_PER_VOXEL;
        let pick = |i: usize| {
            if d[i] >= 0 {
                (1, (lower[i] + FIXED_PER_VOXEL - qa[i]) as u32)
            } else {
                (-1, (qa[i] - lower[i]) as u32)
            }
        };
        let (s0, n0) = pick(0);
        let (s1, n1) = pick(1);
        let (s2, n2) = pick(2);
        Self {
            v,
            step: IVec3::new(s0, s1, s2),
            ad: d.abs().as_uvec3(),
            nb: UVec3::new(n0, n1, n2),
            left: (ve - v).abs().as_uvec3(),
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
    /// next boundary comes first, ties to the lower axis. Same formulation as
    /// `dda_step` in dda.wgsl.
    pub fn step(&mut self) {
        let (nb, ad) = (self.nb, self.ad);
        let can = self.left.cmpgt(UVec3::ZERO);
        let (cx, cy, cz) = (can.test(0), can.test(1), can.test(2));
        let y_first = cy && (!cx || nb.y.wrapping_mul(ad.x) < nb.x.wrapping_mul(ad.y));
        let (n1, d1) = if y_first { (nb.y, ad.y) } else { (nb.x, ad.x) };
        let c1 = cx || cy;
        let z_first = cz && (!c1 || nb.z.wrapping_mul(d1) < n1.wrapping_mul(ad.z));
        let axis = if z_first {
            2
        } else if y_first {
            1
        } else {
            0
        };
        self.v[axis] += self.step[axis];
        self.nb[axis] += FIXED_PER_VOXEL as u32;
        self.left[axis] -= 1;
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
