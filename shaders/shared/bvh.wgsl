// Closest-hit BVH traversal of ray packets. Keep in sync with src/scene/bvh.rs
// (cast_ray, slab, intersect_triangle, safe_inverse): per ray, the same tests.
// Needs: types.wgsl, and the bindings `bvh_nodes` and `bvh_triangles` in the kernel.


// Packets: four rays from one origin (a 2x2 pixel block), traversed together.
// Each node and triangle is fetched once for the four rays, and the terms of
// the box and triangle tests that depend only on the origin are shared; a node
// is entered when any of the four rays enters it before its own closest hit.
// Per ray the tests are cast_ray's, so each ray's closest hit is the CPU
// twin's (on exact ties in t the triangle may differ; t does not).
// One flat loop (no nested loops: llvmpipe miscompiled a nested pop loop).

struct RayHit4 {
    t: vec4<f32>,
    triangle: vec4<u32>,
}

// Four directions, one vector per axis.
struct Dirs4 {
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
}

// Per ray: entry parameter into the node's box, or -1 when missed before t_max.
fn slab4(n: BvhNode, o: vec3<f32>, inv: Dirs4, t_max: vec4<f32>) -> vec4<f32> {
    let a = n.min - o;
    let b = n.max - o;
    let t0x = a.x * inv.x;
    let t1x = b.x * inv.x;
    let t0y = a.y * inv.y;
    let t1y = b.y * inv.y;
    let t0z = a.z * inv.z;
    let t1z = b.z * inv.z;
    let near = max(max(max(min(t0x, t1x), min(t0y, t1y)), min(t0z, t1z)), vec4<f32>(0.0));
    let far = min(min(min(max(t0x, t1x), max(t0y, t1y)), max(t0z, t1z)), t_max);
    return select(vec4<f32>(-1.0), near, near <= far);
}

// Möller–Trumbore for four rays from o; t > 0 per hit ray, -1 otherwise.
fn intersect_triangle4(tri: Triangle, o: vec3<f32>, d: Dirs4) -> vec4<f32> {
    let e1 = tri.e1.xyz;
    let e2 = tri.e2.xyz;
    // p = d x e2, per ray
    let px = d.y * e2.z - d.z * e2.y;
    let py = d.z * e2.x - d.x * e2.z;
    let pz = d.x * e2.y - d.y * e2.x;
    let det = e1.x * px + e1.y * py + e1.z * pz;
    let inv_det = 1.0 / det;
    let s = o - tri.v0.xyz;
    let u = (s.x * px + s.y * py + s.z * pz) * inv_det;
    var ok = abs(det) >= vec4<f32>(1e-14) & u >= vec4<f32>(0.0) & u <= vec4<f32>(1.0);
    if !any(ok) {
        return vec4<f32>(-1.0);
    }
    // Shared by the four rays: q = s x e1 and e2 . q.
    let q = cross(s, e1);
    let v = (d.x * q.x + d.y * q.y + d.z * q.z) * inv_det;
    let t = vec4<f32>(dot(e2, q)) * inv_det;
    ok = ok & v >= vec4<f32>(0.0) & (u + v) <= vec4<f32>(1.0) & t > vec4<f32>(1e-6);
    return select(vec4<f32>(-1.0), t, ok);
}

fn safe_inverse4(d: vec4<f32>) -> vec4<f32> {
    let tiny = abs(d) < vec4<f32>(1e-20);
    let signed_big = select(vec4<f32>(1e20), vec4<f32>(-1e20), d < vec4<f32>(0.0));
    return select(1.0 / d, signed_big, tiny);
}

// Smallest entry parameter among the rays that enter (inf if none).
fn nearest_entry(e: vec4<f32>) -> f32 {
    let m = select(vec4<f32>(3.0e38), e, e >= vec4<f32>(0.0));
    return min(min(m.x, m.y), min(m.z, m.w));
}

// Closest hits of four rays o + t * d_k with t <= t_max_k (t_max_k < 0: ray unused).
fn bvh_closest_hit4(o: vec3<f32>, d: Dirs4, t_max: vec4<f32>) -> RayHit4 {
    let inv = Dirs4(safe_inverse4(d.x), safe_inverse4(d.y), safe_inverse4(d.z));
    var best = RayHit4(t_max, vec4<u32>(BVH_NO_HIT));
    var stack: array<u32, BVH_MAX_STACK>;
    var sp = 0u;
    var node = 0u;
    var test_box = true;
    loop {
        let n = bvh_nodes[node];
        if test_box && all(slab4(n, o, inv, best.t) < vec4<f32>(0.0)) {
            if sp == 0u {
                break;
            }
            sp--;
            node = stack[sp];
            continue;
        }
        if n.count > 0u {
            for (var i = n.first; i < n.first + n.count; i++) {
                let t = intersect_triangle4(bvh_triangles[i], o, d);
                let closer = t > vec4<f32>(0.0) & t <= best.t;
                best.t = select(best.t, t, closer);
                best.triangle = select(best.triangle, vec4<u32>(i), closer);
            }
        } else {
            let c0 = n.first;
            let c1 = n.first + 1u;
            let e0 = slab4(bvh_nodes[c0], o, inv, best.t);
            let e1 = slab4(bvh_nodes[c1], o, inv, best.t);
            let h0 = any(e0 >= vec4<f32>(0.0));
            let h1 = any(e1 >= vec4<f32>(0.0));
            if h0 && h1 {
                let near_first = nearest_entry(e0) <= nearest_entry(e1);
                stack[sp] = select(c0, c1, near_first);
                sp++;
                node = select(c1, c0, near_first);
                test_box = false;
                continue;
            }
            if h0 || h1 {
                node = select(c1, c0, h0);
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
