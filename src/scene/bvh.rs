//! Triangle BVH: built on the CPU with `obvhs` (PLOC + SAH-driven reinsertion
//! and leaf collapse), flattened into the Pod arrays the GPU traverses, plus
//! the CPU traversals that are the reference for `shaders/shared/bvh.wgsl`:
//! `cast_ray4` is the twin of `bvh_closest_hit4` (2×2 packets, what the
//! depth renderers run) and `cast_ray` the same tests for one ray (what
//! every other ray query uses). Keep all three in sync: per ray, the same
//! box and triangle tests, so each ray's closest hit agrees (on exact ties
//! in t the triangle may differ, t does not).

use std::time::Duration;

use glam::{Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::bvh2::builder::build_bvh2_from_tris;

use super::mesh::TriangleMesh;
use crate::error::{Error, Result};
use crate::gpu::types::{GpuBvhNode, GpuTriangle};

/// Traversal stack size in the shader; trees deeper than this are rejected.
pub const MAX_STACK: usize = crate::gpu::constants::BVH_MAX_STACK as usize;

/// A flattened BVH over a mesh's triangles, ready for upload.
#[derive(Clone, Debug)]
pub struct FlatBvh {
    pub nodes: Vec<GpuBvhNode>,
    /// Triangles in leaf order.
    pub triangles: Vec<GpuTriangle>,
    /// For each entry of `triangles`, its index in the source mesh.
    pub source_triangle: Vec<u32>,
    /// Deepest leaf (root = 1).
    pub depth: usize,
}

/// A ray hit: z-depth/parameter `t` along the (unnormalised) direction, and the source triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
}

impl FlatBvh {
    /// Builds the BVH. Errors if the mesh is empty or the tree is too deep for the GPU stack.
    pub fn build(mesh: &TriangleMesh) -> Result<Self> {
        if mesh.triangles.is_empty() {
            return Err(Error::invalid(
                "scene",
                "cannot build a BVH over zero triangles",
            ));
        }
        let tris: Vec<obvhs::triangle::Triangle> = (0..mesh.triangles.len())
            .map(|i| {
                let [a, b, c] = mesh.corners(i);
                obvhs::triangle::Triangle {
                    v0: a.into(),
                    v1: b.into(),
                    v2: c.into(),
                }
            })
            .collect();
        let mut params = BvhBuildParams::medium_build();
        params.max_prims_per_leaf = 4;
        let bvh = build_bvh2_from_tris(&tris, params, &mut Duration::default());

        let nodes: Vec<GpuBvhNode> = bvh
            .nodes
            .iter()
            .map(|n| GpuBvhNode {
                min: n.aabb.min.to_array(),
                first: n.first_index,
                max: n.aabb.max.to_array(),
                count: n.prim_count,
            })
            .collect();
        let source_triangle = bvh.primitive_indices.clone();
        let triangles = source_triangle
            .iter()
            .map(|&i| {
                let [a, b, c] = mesh.corners(i as usize);
                GpuTriangle {
                    v0: a.extend(0.0).to_array(),
                    e1: (b - a).extend(0.0).to_array(),
                    e2: (c - a).extend(0.0).to_array(),
                }
            })
            .collect();
        let depth = tree_depth(&nodes);
        if depth > MAX_STACK {
            return Err(Error::invalid(
                "scene",
                format!("BVH depth {depth} exceeds the traversal stack ({MAX_STACK})"),
            ));
        }
        Ok(Self {
            nodes,
            triangles,
            source_triangle,
            depth,
        })
    }

    /// Closest hit with `0 < t <= t_max` along `origin + t * dir` (dir need not be unit).
    pub fn cast_ray(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        let d = Vec3A::from(dir);
        let mut ray = OneRay {
            o: Vec3A::from(origin),
            d,
            inv: safe_inverse(d),
            best_t: t_max,
            best: None,
        };
        self.traverse(&mut ray);
        ray.best.map(|i| Hit {
            t: ray.best_t,
            triangle: self.source_triangle[i as usize],
        })
    }

    /// Closest hits of four rays `origin + t * dirs[k]` with
    /// `0 < t <= t_max[k]` (`t_max[k] < 0`: ray unused, `None`), traversed
    /// together: the CPU twin of `bvh_closest_hit4` in bvh.wgsl, which the
    /// depth kernel runs per 2×2 pixel block. A node is entered when any of
    /// the four rays enters it before its own closest hit; each node and
    /// triangle is fetched once for the four, and the tests run on four
    /// lanes at once. Per ray the triangle test is [`FlatBvh::cast_ray`]'s,
    /// operation for operation, so each ray's t is the one `cast_ray`
    /// finds (tested bit for bit on rendered frames); on exact ties the
    /// triangle may differ.
    pub fn cast_ray4(&self, origin: Vec3, dirs: [Vec3; 4], t_max: [f32; 4]) -> [Option<Hit>; 4] {
        let d = Dirs4 {
            x: Vec4::from_array(dirs.map(|v| v.x)),
            y: Vec4::from_array(dirs.map(|v| v.y)),
            z: Vec4::from_array(dirs.map(|v| v.z)),
        };
        let mut rays = FourRays {
            o: Vec3A::from(origin),
            d,
            inv: Dirs4 {
                x: safe_inverse4(d.x),
                y: safe_inverse4(d.y),
                z: safe_inverse4(d.z),
            },
            best_t: Vec4::from_array(t_max),
            best: [u32::MAX; 4],
        };
        self.traverse(&mut rays);
        let t = rays.best_t.to_array();
        std::array::from_fn(|k| {
            (rays.best[k] != u32::MAX).then(|| Hit {
                t: t[k],
                triangle: self.source_triangle[rays.best[k] as usize],
            })
        })
    }

    /// Closest-hit traversal shared by one ray and a packet (the loop of
    /// `bvh_closest_hit4`): boxes are entered nearest first, popped boxes
    /// are tested again against the closest hits found since they were
    /// pushed.
    fn traverse(&self, rays: &mut impl Rays) {
        let mut stack = [0u32; MAX_STACK];
        let mut sp = 0usize;
        let mut node = 0u32;
        // Popped nodes (and the root) still need their box tested against the closest hits.
        let mut test_box = true;
        loop {
            let n = &self.nodes[node as usize];
            if test_box && rays.entry(n).is_none() {
                if sp == 0 {
                    break;
                }
                sp -= 1;
                node = stack[sp];
                continue;
            }
            if n.count > 0 {
                for i in n.first..n.first + n.count {
                    rays.test_triangle(&self.triangles[i as usize], i);
                }
            } else {
                let (c0, c1) = (n.first, n.first + 1);
                let h0 = rays.entry(&self.nodes[c0 as usize]);
                let h1 = rays.entry(&self.nodes[c1 as usize]);
                match (h0, h1) {
                    (Some(t0), Some(t1)) => {
                        let (near, far) = if t0 <= t1 { (c0, c1) } else { (c1, c0) };
                        stack[sp] = far;
                        sp += 1;
                        node = near;
                        test_box = false;
                        continue;
                    }
                    (Some(_), None) | (None, Some(_)) => {
                        node = if h0.is_some() { c0 } else { c1 };
                        test_box = false;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            if sp == 0 {
                break;
            }
            sp -= 1;
            node = stack[sp];
            test_box = true;
        }
    }
}

/// What the traversal asks of the rays it carries.
trait Rays {
    /// The nearest entry parameter into `n`'s box among the rays that enter
    /// it before their closest hit so far; `None` when none does.
    fn entry(&self, n: &GpuBvhNode) -> Option<f32>;
    /// Tests triangle `i` (leaf order) and keeps it where it is closer.
    fn test_triangle(&mut self, tri: &GpuTriangle, i: u32);
}

/// One ray and its closest hit so far.
struct OneRay {
    o: Vec3A,
    d: Vec3A,
    inv: Vec3A,
    best_t: f32,
    best: Option<u32>,
}

impl Rays for OneRay {
    fn entry(&self, n: &GpuBvhNode) -> Option<f32> {
        slab(n, self.o, self.inv, self.best_t)
    }

    fn test_triangle(&mut self, tri: &GpuTriangle, i: u32) {
        if let Some(t) = intersect_triangle(tri, self.o, self.d)
            && t <= self.best_t
        {
            self.best_t = t;
            self.best = Some(i);
        }
    }
}

/// Four rays from one origin, one vector per axis (a 2×2 pixel packet).
#[derive(Clone, Copy, Debug)]
struct Dirs4 {
    x: Vec4,
    y: Vec4,
    z: Vec4,
}

/// A 2×2 packet and its closest hits so far (`u32::MAX`: none yet).
struct FourRays {
    o: Vec3A,
    d: Dirs4,
    inv: Dirs4,
    best_t: Vec4,
    best: [u32; 4],
}

impl Rays for FourRays {
    fn entry(&self, n: &GpuBvhNode) -> Option<f32> {
        let e = slab4(n, self.o, &self.inv, self.best_t);
        e.cmpge(Vec4::ZERO).any().then(|| nearest_entry(e))
    }

    fn test_triangle(&mut self, tri: &GpuTriangle, i: u32) {
        let t = intersect_triangle4(tri, self.o, &self.d);
        let closer = t.cmpgt(Vec4::ZERO) & t.cmple(self.best_t);
        if closer.any() {
            self.best_t = Vec4::select(closer, t, self.best_t);
            for (k, b) in self.best.iter_mut().enumerate() {
                if closer.test(k) {
                    *b = i;
                }
            }
        }
    }
}

/// [`safe_inverse`] on four lanes (the huge value takes `d`'s sign, −0 included).
fn safe_inverse4(d: Vec4) -> Vec4 {
    let big = Vec4::splat(1e20).copysign(d);
    Vec4::select(d.abs().cmplt(Vec4::splat(1e-20)), big, Vec4::ONE / d)
}

/// Per ray: the entry parameter into the node's box, or −1 when the ray
/// misses it before its `t_max` ([`slab`] on four lanes).
fn slab4(n: &GpuBvhNode, o: Vec3A, inv: &Dirs4, t_max: Vec4) -> Vec4 {
    let a = Vec3A::from(n.min) - o;
    let b = Vec3A::from(n.max) - o;
    let (t0x, t1x) = (inv.x * a.x, inv.x * b.x);
    let (t0y, t1y) = (inv.y * a.y, inv.y * b.y);
    let (t0z, t1z) = (inv.z * a.z, inv.z * b.z);
    let near = t0x
        .min(t1x)
        .max(t0y.min(t1y))
        .max(t0z.min(t1z))
        .max(Vec4::ZERO);
    let far = t0x.max(t1x).min(t0y.max(t1y)).min(t0z.max(t1z)).min(t_max);
    Vec4::select(near.cmple(far), near, Vec4::splat(-1.0))
}

/// Smallest entry parameter among the rays that enter (∞ if none).
fn nearest_entry(e: Vec4) -> f32 {
    Vec4::select(e.cmpge(Vec4::ZERO), e, Vec4::splat(f32::INFINITY)).min_element()
}

/// [`intersect_triangle`] for four rays from `o`: t > 0 per hit ray, −1
/// otherwise. Each lane computes what the scalar test computes, in the same
/// order (glam's `cross` and `dot` are these products and sums).
fn intersect_triangle4(tri: &GpuTriangle, o: Vec3A, d: &Dirs4) -> Vec4 {
    let v0 = Vec3A::from_slice(&tri.v0[..3]);
    let e1 = Vec3A::from_slice(&tri.e1[..3]);
    let e2 = Vec3A::from_slice(&tri.e2[..3]);
    // p = d × e2, per ray.
    let px = d.y * e2.z - d.z * e2.y;
    let py = d.z * e2.x - d.x * e2.z;
    let pz = d.x * e2.y - d.y * e2.x;
    let det = px * e1.x + py * e1.y + pz * e1.z;
    let inv_det = Vec4::ONE / det;
    let s = o - v0;
    let u = (px * s.x + py * s.y + pz * s.z) * inv_det;
    let mut ok = !det.abs().cmplt(Vec4::splat(1e-14)) & u.cmpge(Vec4::ZERO) & u.cmple(Vec4::ONE);
    if !ok.any() {
        return Vec4::splat(-1.0);
    }
    // Shared by the four rays: q = s × e1 and e2 · q.
    let q = s.cross(e1);
    let v = (d.x * q.x + d.y * q.y + d.z * q.z) * inv_det;
    let t = Vec4::splat(e2.dot(q)) * inv_det;
    ok = ok & !v.cmplt(Vec4::ZERO) & !(u + v).cmpgt(Vec4::ONE) & t.cmpgt(Vec4::splat(1e-6));
    Vec4::select(ok, t, Vec4::splat(-1.0))
}

fn tree_depth(nodes: &[GpuBvhNode]) -> usize {
    let mut max = 0;
    let mut stack = vec![(0u32, 1usize)];
    while let Some((i, d)) = stack.pop() {
        max = max.max(d);
        let n = &nodes[i as usize];
        if n.count == 0 {
            stack.push((n.first, d + 1));
            stack.push((n.first + 1, d + 1));
        }
    }
    max
}

/// Component-wise 1/d with zeros replaced by a huge value of the right sign
/// (keeps the slab test free of 0·∞). Mirrors `safe_inverse` in bvh.wgsl.
pub fn safe_inverse(d: Vec3A) -> Vec3A {
    let f = |x: f32| {
        if x.abs() < 1e-20 {
            if x.is_sign_negative() { -1e20 } else { 1e20 }
        } else {
            1.0 / x
        }
    };
    Vec3A::new(f(d.x), f(d.y), f(d.z))
}

/// Entry parameter of the ray into the node's box if it is hit before `t_max`.
fn slab(n: &GpuBvhNode, o: Vec3A, inv: Vec3A, t_max: f32) -> Option<f32> {
    let t0 = (Vec3A::from(n.min) - o) * inv;
    let t1 = (Vec3A::from(n.max) - o) * inv;
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(t_max);
    (near <= far).then_some(near)
}

/// Möller–Trumbore, two-sided. Returns t > 0 on a hit. Mirrors `intersect_triangle` in bvh.wgsl.
fn intersect_triangle(tri: &GpuTriangle, o: Vec3A, d: Vec3A) -> Option<f32> {
    let v0 = Vec3A::from_slice(&tri.v0[..3]);
    let e1 = Vec3A::from_slice(&tri.e1[..3]);
    let e2 = Vec3A::from_slice(&tri.e2[..3]);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = o - v0;
    let u = s.dot(p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv_det;
    (t > 1e-6).then_some(t)
}
