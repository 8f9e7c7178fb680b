// Closest-hit BVH traversal. Keep in sync with src/scene/bvh.rs (cast_ray,
// slab, intersect_triangle, safe_inverse): same node order, same tests.
// Needs: types.wgsl, and the bindings `bvh_nodes` and `bvh_triangles` in the kernel.

const BVH_MAX_STACK: u32 = 64u;
const BVH_NO_HIT: u32 = 0xffffffffu;

struct RayHit {
    t: f32,
    // Index into bvh_triangles (leaf order), or BVH_NO_HIT.
    triangle: u32,
}

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let tiny = abs(d) < vec3<f32>(1e-20);
    let signed_big = select(vec3<f32>(1e20), vec3<f32>(-1e20), d < vec3<f32>(0.0));
    return select(1.0 / d, signed_big, tiny);
}

// Entry parameter into the node's box, or -1 when missed before t_max.
fn slab(n: BvhNode, o: vec3<f32>, inv: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (n.min - o) * inv;
    let t1 = (n.max - o) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let near = max(max(max(lo.x, lo.y), lo.z), 0.0);
    let far = min(min(min(hi.x, hi.y), hi.z), t_max);
    return select(-1.0, near, near <= far);
}

// Möller–Trumbore, two-sided; returns t > 0 on a hit, -1 otherwise.
fn intersect_triangle(tri: Triangle, o: vec3<f32>, d: vec3<f32>) -> f32 {
    let e1 = tri.e1.xyz;
    let e2 = tri.e2.xyz;
    let p = cross(d, e2);
    let det = dot(e1, p);
    if abs(det) < 1e-14 {
        return -1.0;
    }
    let inv_det = 1.0 / det;
    let s = o - tri.v0.xyz;
    let u = dot(s, p) * inv_det;
    if u < 0.0 || u > 1.0 {
        return -1.0;
    }
    let q = cross(s, e1);
    let v = dot(d, q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return -1.0;
    }
    let t = dot(e2, q) * inv_det;
    return select(-1.0, t, t > 1e-6);
}

// Closest hit with t <= t_max along o + t * d (d need not be unit length).
// One flat loop (no nested loops: llvmpipe miscompiled a nested pop loop).
fn bvh_closest_hit(o: vec3<f32>, d: vec3<f32>, t_max: f32) -> RayHit {
    let inv = safe_inverse(d);
    var best = RayHit(t_max, BVH_NO_HIT);
    var stack: array<u32, BVH_MAX_STACK>;
    var sp = 0u;
    var node = 0u;
    // Popped nodes (and the root) still need their box tested against best.t.
    var test_box = true;
    loop {
        let n = bvh_nodes[node];
        if test_box && slab(n, o, inv, best.t) < 0.0 {
            if sp == 0u {
                break;
            }
            sp--;
            node = stack[sp];
            continue;
        }
        if n.count > 0u {
            for (var i = n.first; i < n.first + n.count; i++) {
                let t = intersect_triangle(bvh_triangles[i], o, d);
                if t > 0.0 && t <= best.t {
                    best = RayHit(t, i);
                }
            }
        } else {
            let c0 = n.first;
            let c1 = n.first + 1u;
            let t0 = slab(bvh_nodes[c0], o, inv, best.t);
            let t1 = slab(bvh_nodes[c1], o, inv, best.t);
            if t0 >= 0.0 && t1 >= 0.0 {
                let near_first = t0 <= t1;
                stack[sp] = select(c0, c1, near_first);
                sp++;
                node = select(c1, c0, near_first);
                test_box = false;
                continue;
            }
            if t0 >= 0.0 || t1 >= 0.0 {
                node = select(c1, c0, t0 >= 0.0);
                test_box = false;
                continue;
            }
        }
        if sp == 0u {
            break;
        }
        sp--;
        node = stack[sp];
        test_box = true;
    }
    return best;
}
