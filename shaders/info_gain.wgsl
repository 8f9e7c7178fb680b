// map → gain: for a batch of candidate camera poses, cast a grid of rays
// through the occupancy map and measure the unknown space each would reveal.
// One invocation per (pose, ray). A ray walks the exact voxel DDA from the
// camera to max depth and stops at the first occupied voxel; every unknown
// voxel it passes counts once (`count`) and adds ω·d²·s (`weight`): ω the
// ray's solid angle (cos³θ / (fx·fy) for a pixel θ off axis), d the voxel's
// distance from the camera voxel and s the ray length per visited voxel, in
// voxel units. Summed over a pose's
// rays, weight × voxel³ estimates the unknown volume (m³) in the frustum
// without counting a voxel once per ray that crosses it near the camera.
// CPU twin: info_gain_cpu (src/map/info_gain.rs).

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(1) var<uniform> gain: GainParams;
@group(0) @binding(2) var<storage, read> world_from_camera: array<mat4x4<f32>>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> voxels: array<atomic<u32>>;
// Per ray: [count, bitcast weight], [pose][v][u].
@group(0) @binding(5) var<storage, read_write> per_ray: array<vec2<u32>>;
// Shards 1-3 of the voxel words, when the table is split (shared/block_shards.wgsl).
@group(0) @binding(6) var<storage, read_write> voxels1: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> voxels2: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read_write> voxels3: array<atomic<u32>>;

// State of voxel v (unknown when its block does not exist).
fn state_at(v: vec3<i32>) -> u32 {
    var key: vec2<u32>;
    if !pack_key(block_of(v), &key) {
        return STATE_UNKNOWN;
    }
    let slot = table_lookup(key, map.block_mask, map.max_probes);
    if slot == NOT_FOUND {
        return STATE_UNKNOWN;
    }
    return voxel_state(voxel_load(slot, local_index(v)), map);
}

// The pose index is workgroup_id.z (= gid.z): uniform, so loaded once per SIMD group.
@compute @workgroup_size(8, 8, 1)
fn info_gain(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    if gid.x >= gain.width || gid.y >= gain.height || wg.z >= gain.pose_count {
        return;
    }
    let index = (wg.z * gain.height + gid.y) * gain.width + gid.x;
    let pose = world_from_camera[wg.z];
    let dir_cam = vec3<f32>(
        (f32(gid.x) + 0.5 - gain.cx) / gain.fx,
        (f32(gid.y) + 0.5 - gain.cy) / gain.fy,
        1.0,
    );
    let inv_len = inverseSqrt(dot(dir_cam, dir_cam));
    let omega = gain.ray_solid_angle * inv_len * inv_len * inv_len;
    let origin = pose[3].xyz;
    let end = origin + (pose * vec4<f32>(dir_cam, 0.0)).xyz * gain.max_depth_m;
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    if !to_fixed(origin, map, &qa) || !to_fixed(end, map, &qb) {
        per_ray[index] = vec2<u32>(0u);
        return;
    }
    var dda = dda_init(qa, qb);
    let v0 = dda.v;
    let steps = dda.left.x + dda.left.y + dda.left.z;
    let dv = vec3<f32>(qb - qa) / f32(FIXED_PER_VOXEL);
    // Ray length (voxels) per visited voxel.
    let per_visit = length(dv) / f32(max(steps, 1u));
    var count = 0u;
    var weight = 0.0;
    var block = vec3<i32>(0x7fffffff);
    var slot = NOT_FOUND;
    loop {
        let b = block_of(dda.v);
        if any(b != block) {
            block = b;
            var key: vec2<u32>;
            slot = NOT_FOUND;
            if pack_key(b, &key) {
                slot = table_lookup(key, map.block_mask, map.max_probes);
            }
        }
        var state = STATE_UNKNOWN;
        if slot != NOT_FOUND {
            state = voxel_state(voxel_load(slot, local_index(dda.v)), map);
        }
        if state == STATE_OCCUPIED {
            break;
        }
        if state == STATE_UNKNOWN {
            let d = dda.v - v0;
            count += 1u;
            weight += omega * f32(dot(d, d)) * per_visit;
        }
        if dda_done(dda) {
            break;
        }
        dda_step(&dda);
    }
    per_ray[index] = vec2<u32>(count, bitcast<u32>(weight));
}
