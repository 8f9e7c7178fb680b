// Copies the slots touched this frame (keys and data) into a compact buffer
// for readback, so the CPU mirror of the map is updated with what changed.
// One invocation per output word. Output entry t: [key0, key1, data...].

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
fn gather(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = gid.x + gid.y * groups.x * 64u;
    let stride = params.words_per_slot + 2u;
    let t = w / stride;
    if t >= params.count {
        return;
    }
    let k = w % stride;
    let slot = touched[t];
    if k < 2u {
        out[w] = keys[2u * slot + k];
    } else {
        out[w] = data[slot * params.words_per_slot + k - 2u];
    }
}
