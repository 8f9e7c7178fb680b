//! Known-free clearance for motion planning: a dense grid over the map's
//! observed extent where every voxel stores its distance to the nearest voxel
//! that is not known free (occupied or unknown), from an exact squared
//! Euclidean distance transform (Felzenszwalb & Huttenlocher). A position is
//! safe for a robot of radius r when its voxel's clearance is at least r, so
//! the robot only moves through known-free space.

use glam::{IVec3, Vec3};

use crate::geom::{Aabb, floor_ivec3};
use crate::map::{MapView, VoxelState};

/// Distances to the nearest non-free voxel, metres, on a dense grid.
pub struct ClearanceGrid {
    pub voxel_m: f32,
    pub origin: IVec3,
    pub dims: IVec3,
    dist_m: Vec<f32>,
}

/// "Far away" squared distance; finite so that f + q² keeps q² in f64.
const FAR: f64 = 1e12;

/// 1D squared distance transform of `f` (Felzenszwalb & Huttenlocher 2012):
/// out[q] = min_p (q − p)² + f[p].
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let inter = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    for q in 1..n {
        let mut s = inter(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = inter(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

impl ClearanceGrid {
    /// Builds the grid over the observed voxels' bounds (plus `margin_m`),
    /// clipped to `limit` when given.
    pub fn build(map: &dyn MapView, margin_m: f32, limit: Option<&Aabb>) -> ClearanceGrid {
        let s = map.voxel_size();
        let (mut lo, mut hi) = map
            .allocated_voxel_range()
            .unwrap_or((IVec3::ZERO, IVec3::ZERO));
        let m = (margin_m / s).ceil() as i32;
        lo -= IVec3::splat(m);
        hi += IVec3::splat(m);
        if let Some(l) = limit {
            lo = lo.max(floor_ivec3(l.min / s) - IVec3::ONE);
            hi = hi.min(floor_ivec3(l.max / s) + IVec3::ONE);
            hi = hi.max(lo);
        }
        let dims = hi - lo + IVec3::ONE;
        let (nx, ny, nz) = (dims.x as usize, dims.y as usize, dims.z as usize);
        let n = nx * ny * nz;
        let mut f = vec![FAR; n];
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let v = lo + IVec3::new(x as i32, y as i32, z as i32);
                    if map.state(v) != VoxelState::Free {
                        f[x + nx * (y + ny * z)] = 0.0;
                    }
                }
            }
        }
        let len = nx.max(ny).max(nz);
        let (mut buf, mut out, mut vv, mut zz) = (
            vec![0.0f64; len],
            vec![0.0f64; len],
            vec![0usize; len],
            vec![0.0f64; len + 1],
        );
        // Transform along x, y, z in turn.
        for (axis_len, stride, others) in [
            (nx, 1usize, vec![(ny, nx), (nz, nx * ny)]),
            (ny, nx, vec![(nx, 1), (nz, nx * ny)]),
            (nz, nx * ny, vec![(nx, 1), (ny, nx)]),
        ] {
            let (n1, s1) = others[0];
            let (n2, s2) = others[1];
            for b in 0..n2 {
                for a in 0..n1 {
                    let base = a * s1 + b * s2;
                    for i in 0..axis_len {
                        buf[i] = f[base + i * stride];
                    }
                    edt_1d(&buf[..axis_len], &mut out[..axis_len], &mut vv, &mut zz);
                    for i in 0..axis_len {
                        f[base + i * stride] = out[i];
                    }
                }
            }
        }
        let dist_m = f.into_iter().map(|d2| (d2.sqrt() as f32) * s).collect();
        ClearanceGrid {
            voxel_m: s,
            origin: lo,
            dims,
            dist_m,
        }
    }

    /// Clearance of the voxel containing `p`, metres (0 outside the grid).
    pub fn clearance(&self, p: Vec3) -> f32 {
        let v = floor_ivec3(p / self.voxel_m) - self.origin;
        if v.cmplt(IVec3::ZERO).any() || v.cmpge(self.dims).any() {
            return 0.0;
        }
        self.dist_m[(v.x + self.dims.x * (v.y + self.dims.y * v.z)) as usize]
    }

    /// True when a robot of radius `r` fits at `p` in known-free space.
    pub fn is_safe(&self, p: Vec3, r: f32) -> bool {
        self.clearance(p) >= r
    }

    /// True when the straight motion a → b keeps clearance `r` (checked every half voxel).
    pub fn segment_safe(&self, a: Vec3, b: Vec3, r: f32) -> bool {
        let steps = ((b - a).length() / (0.5 * self.voxel_m)).ceil().max(1.0) as usize;
        (0..=steps).all(|i| self.is_safe(a.lerp(b, i as f32 / steps as f32), r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edt_matches_brute_force_in_1d() {
        let f = [FAR, 0.0, FAR, FAR, FAR, 0.0, FAR, FAR];
        let mut out = [0.0; 8];
        edt_1d(&f, &mut out, &mut [0; 8], &mut [0.0; 9]);
        let expect = [1.0, 0.0, 1.0, 4.0, 1.0, 0.0, 1.0, 4.0];
        // Brute force on a random profile.
        let g: Vec<f64> = (0..40)
            .map(|i| {
                if (i * 7) % 9 == 0 {
                    0.0
                } else if i % 5 == 0 {
                    3.0
                } else {
                    FAR
                }
            })
            .collect();
        let mut o2 = vec![0.0; 40];
        edt_1d(&g, &mut o2, &mut [0; 40], &mut [0.0; 41]);
        for (q, got) in o2.iter().enumerate() {
            let bf = (0..40)
                .map(|p| ((q as f64 - p as f64).powi(2)) + g[p])
                .fold(f64::INFINITY, f64::min);
            assert_eq!(*got, bf);
        }
        assert_eq!(out, expect);
    }
}
