// Copies the slots touched this frame (keys and data) into a compact buffer
// for readback, so the CPU mirror of the map is updated with what changed.
// Output entry t: [key0, key1, data...].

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

// Touched slots of each workgroup's 64 entries.
var<workgroup> slots: array<u32, 64>;

// One workgroup per 64 entries; words_per_slot is a power of two (shifts, not divisions).
@compute @workgroup_size(64, 1, 1)
fn gather(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    // local_invocation_id.x, not local_invocation_index: llvmpipe derives the
    // index from all three id components (integer divisions per SIMD lane).
    let lane = local.x;
    let first = (wg.x + wg.y * groups.x) * 64u;
    let w = params.words_per_slot;
    let stride = w + 2u;
    let t = first + lane;
    if t < params.count {
        let slot = touched[t];
        slots[lane] = slot;
        out[t * stride] = keys[2u * slot];
        out[t * stride + 1u] = keys[2u * slot + 1u];
    }
    workgroupBarrier();
    let shift = countTrailingZeros(w);
    for (var it = 0u; it < w; it++) {
        let idx = lane + 64u * it;
        let j = idx >> shift;
        let k = idx & (w - 1u);
        if first + j < params.count {
            out[(first + j) * stride + 2u + k] = data[slots[j] * w + k];
        }
    }
}
