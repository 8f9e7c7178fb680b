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
    // fixed units per cell (16: voxels)
    unit: u32,
}

fn dda_init(qa: vec3<i32>, qb: vec3<i32>) -> Dda {
    return dda_init_level(qa, qb, 4u);
}

// The same walk over cells of 2^shift fixed units: shift 4 is voxels, 7 is
// blocks of 8³ voxels. Block boundaries are voxel boundaries crossed at the
// same parameter and ties break the same way, so the block walk visits
// exactly the blocks of the voxel walk's voxels, in order.
fn dda_init_level(qa: vec3<i32>, qb: vec3<i32>, shift: u32) -> Dda {
    var s: Dda;
    let unit = 1 << shift;
    s.unit = u32(unit);
    s.v = qa >> vec3<u32>(shift);
    let ve = qb >> vec3<u32>(shift);
    let d = qb - qa;
    s.step = select(vec3<i32>(-1), vec3<i32>(1), d >= vec3<i32>(0));
    s.ad = vec3<u32>(abs(d));
    s.left = vec3<u32>(abs(ve - s.v));
    let lower = s.v * unit;
    s.nb = vec3<u32>(select(qa - lower, lower + vec3<i32>(unit) - qa, d >= vec3<i32>(0)));
    return s;
}

fn dda_done(s: Dda) -> bool {
    return all(s.left == vec3<u32>(0u));
}

// Moves to the next voxel (call only when !dda_done): along the axis whose
// next boundary comes first (crossing time nb_i / ad_i, compared by
// cross-multiplication), ties to the lower axis. Branch-free: llvmpipe runs
// this per SIMD lane, and dynamic vector indexing would spill to memory.
fn dda_step(s: ptr<function, Dda>) {
    let nb = (*s).nb;
    let ad = (*s).ad;
    let can = (*s).left > vec3<u32>(0u);
    // y beats x; then z beats the winner of (x, y).
    let y_first = can.y && (!can.x || nb.y * ad.x < nb.x * ad.y);
    let n1 = select(nb.x, nb.y, y_first);
    let d1 = select(ad.x, ad.y, y_first);
    let c1 = can.x || can.y;
    let z_first = can.z && (!c1 || nb.z * d1 < n1 * ad.z);
    let pick = vec3<bool>(!y_first && !z_first, y_first && !z_first, z_first);
    (*s).v += select(vec3<i32>(0), (*s).step, pick);
    (*s).nb += select(vec3<u32>(0u), vec3<u32>((*s).unit), pick);
    (*s).left -= select(vec3<u32>(0u), vec3<u32>(1u), pick);
}
