// Voxel words, keys and fixed-point coordinates of the voxel map.
// The CPU twin is src/map/voxel.rs; shared constants come from src/gpu/constants.rs.
// Needs: types.wgsl.

// One voxel is one u32: bits 0..15 log-odds (i16, 1/1024 units), bit 16 observed
// (VOXEL_OBSERVED), bit 17 "passed by a ray this frame" (VOXEL_FRAME_MISS), bit 18
// "ended a ray this frame" (VOXEL_FRAME_HIT). Fixed-point coordinates are
// q = v * FIXED_PER_VOXEL + sub-voxel offset; keys store block coordinates biased
// by KEY_BIAS. These constants, the STATE_* codes and every other constant the
// Rust side shares come from the generated prelude (src/gpu/constants.rs).

fn voxel_logodds(word: u32) -> i32 {
    // Sign-extend the low 16 bits.
    return (bitcast<i32>(word << 16u)) >> 16u;
}

fn voxel_state(word: u32, params: MapParams) -> u32 {
    if (word & VOXEL_OBSERVED) == 0u {
        return STATE_UNKNOWN;
    }
    return select(STATE_FREE, STATE_OCCUPIED, voxel_logodds(word) >= params.l_occ);
}

// Fixed-point coordinates of a world point, or false when out of range.
fn to_fixed(p: vec3<f32>, params: MapParams, out: ptr<function, vec3<i32>>) -> bool {
    let s = p * params.fixed_per_m;
    if any(abs(s) > vec3<f32>(FIXED_LIMIT)) || any(s != s) {
        return false;
    }
    *out = floor_to_i32(s);
    return true;
}

// floor(s) as integers, exact for |s| < 2^24 (FIXED_LIMIT), from the float's
// bits. Same result as vec3<i32>(floor(s)), but llvmpipe turns that
// conversion into a saturating one per SIMD lane (a scalar convert, two
// compares and two moves per lane and axis), while these shifts stay vector ops.
fn floor_to_i32(s: vec3<f32>) -> vec3<i32> {
    let b = bitcast<vec3<u32>>(floor(s));
    let e = (b >> vec3<u32>(23u)) & vec3<u32>(0xffu);
    let m = (b & vec3<u32>(0x7fffffu)) | vec3<u32>(0x800000u);
    // |floor(s)| = m >> (150 - e) for exponents 127..150 (1 <= |x| < 2^24); 0 below.
    let shift = min(vec3<u32>(150u) - min(e, vec3<u32>(150u)), vec3<u32>(31u));
    let mag = bitcast<vec3<i32>>(select(m >> shift, vec3<u32>(0u), e < vec3<u32>(127u)));
    return select(mag, -mag, (b & vec3<u32>(0x80000000u)) != vec3<u32>(0u));
}

// Kind of a ray end from its w (back_project.wgsl): 1 a return, 2 a
// free-space ray, 0 anything else (compared as floats, like the CPU twin).
fn ray_kind(w: f32) -> u32 {
    return select(select(0u, RAY_KIND_FREE, w == f32(RAY_KIND_FREE)), RAY_KIND_HIT, w == f32(RAY_KIND_HIT));
}

// Packs a (block or voxel) coordinate into two key words; false when out of range.
fn pack_key(c: vec3<i32>, key: ptr<function, vec2<u32>>) -> bool {
    if any(abs(c) > vec3<i32>(KEY_LIMIT)) {
        return false;
    }
    let b = vec3<u32>(c + vec3<i32>(KEY_BIAS));
    *key = vec2<u32>(b.x | ((b.y & 0x7ffu) << 21u), (b.y >> 11u) | (b.z << 10u));
    return true;
}

fn unpack_key(key: vec2<u32>) -> vec3<i32> {
    let x = key.x & 0x1fffffu;
    let y = (key.x >> 21u) | ((key.y & 0x3ffu) << 11u);
    let z = key.y >> 10u;
    return vec3<i32>(vec3<u32>(x, y, z)) - vec3<i32>(KEY_BIAS);
}

fn hash_key(key: vec2<u32>) -> u32 {
    var h = key.x * 0x9e3779b1u ^ (key.y * 0x85ebca77u + 0x27d4eb2fu);
    h ^= h >> 15u;
    h *= 0x2c1b3c6du;
    h ^= h >> 12u;
    h *= 0x297a2d39u;
    h ^= h >> 15u;
    return h;
}

// Block of a voxel and the voxel's index inside it (x fastest).
fn block_of(v: vec3<i32>) -> vec3<i32> {
    return v >> vec3<u32>(3u);
}

fn local_index(v: vec3<i32>) -> u32 {
    let l = vec3<u32>(v & vec3<i32>(7));
    return l.x | (l.y << 3u) | (l.z << 6u);
}
