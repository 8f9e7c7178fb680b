// Copies the slots touched this frame (keys and data) into a compact buffer
// for readback, so the CPU mirror of the map is updated with what changed.
// One workgroup per touched slot. Output entry t: [key0, key1, data...].

struct GatherParams {
    count: u32,
    words_per_slot: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: GatherParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read> data: array<u32>;
@group(0) @binding(3) var<storage, read> touched: array<u32>;
@group(0) @binding(4) var<storage, read_write> out: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn gather(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let t = wg.x + wg.y * groups.x;
    if t >= params.count {
        return;
    }
    let slot = touched[t];
    let stride = params.words_per_slot + 2u;
    if lane < 2u {
        out[t * stride + lane] = keys[2u * slot + lane];
    }
    for (var k = lane; k < params.words_per_slot; k += 64u) {
        out[t * stride + 2u + k] = data[slot * params.words_per_slot + k];
    }
}
