// Exact integer 3D DDA over voxels between two fixed-point points (16 units
// per voxel). Every voxel the segment passes through is visited once, from
// the start voxel to the end voxel; ties go to the lower axis (x, y, z).
// Integer arithmetic makes the GPU and CPU twins visit identical voxels.
// Keep in sync with src/map/dda.rs.

struct Dda {
    // current voxel
    v: vec3<i32>,
    // +1 / -1 per axis
    step: vec3<i32>,
    // |qb - qa| per axis, fixed units
    ad: vec3<u32>,
    // fixed-unit distance along each axis from qa to the next voxel boundary
    nb: vec3<u32>,
    // boundary crossings left per axis
    left: vec3<u32>,
}

fn dda_init(qa: vec3<i32>, qb: vec3<i32>) -> Dda {
    var s: Dda;
    s.v = qa >> vec3<u32>(4u);
    let ve = qb >> vec3<u32>(4u);
    let d = qb - qa;
    s.step = select(vec3<i32>(-1), vec3<i32>(1), d >= vec3<i32>(0));
    s.ad = vec3<u32>(abs(d));
    s.left = vec3<u32>(abs(ve - s.v));
    let lower = s.v * FIXED_PER_VOXEL;
    s.nb = vec3<u32>(select(qa - lower, lower + vec3<i32>(FIXED_PER_VOXEL) - qa, d >= vec3<i32>(0)));
    return s;
}

fn dda_done(s: Dda) -> bool {
    return all(s.left == vec3<u32>(0u));
}

// Moves to the next voxel (call only when !dda_done). Crossing time along
// axis i is nb_i / ad_i; compare by cross-multiplication.
fn dda_step(s: ptr<function, Dda>) {
    var axis = 3u;
    var best_n = 0u;
    var best_d = 1u;
    for (var i = 0u; i < 3u; i++) {
        if (*s).left[i] == 0u {
            continue;
        }
        if axis == 3u || (*s).nb[i] * best_d < best_n * (*s).ad[i] {
            axis = i;
            best_n = (*s).nb[i];
            best_d = (*s).ad[i];
        }
    }
    (*s).v[axis] += (*s).step[axis];
    (*s).nb[axis] += u32(FIXED_PER_VOXEL);
    (*s).left[axis] -= 1u;
}
