// Grows a hash table: re-inserts every key of the old table into a new one
// (twice the capacity) and copies the slot's data words. One workgroup per
// old slot. Used for both map tables (blocks: 512 words, points: 7 words).
// The result is a table holding the same keys and data; slots differ, so all
// readouts are sorted by key.

struct RehashParams {
    old_capacity: u32,
    new_mask: u32,
    words_per_slot: u32,
    max_probes: u32,
}

@group(0) @binding(0) var<uniform> params: RehashParams;
@group(0) @binding(1) var<storage, read> old_keys: array<u32>;
@group(0) @binding(2) var<storage, read> old_data: array<u32>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> new_data: array<u32>;
// [0] used slots, [1] touched (unused here), [2] overflows, [3] unused
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;

var<workgroup> new_slot: u32;

@compute @workgroup_size(64, 1, 1)
fn rehash(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let old = wg.x + wg.y * groups.x;
    let valid = old < params.old_capacity && old_keys[2u * min(old, params.old_capacity - 1u)] != EMPTY_KEY;
    if lane == 0u {
        new_slot = NOT_FOUND;
        if valid {
            let key = vec2<u32>(old_keys[2u * old], old_keys[2u * old + 1u]);
            var claims = 0u;
            new_slot = table_insert(key, params.new_mask, params.max_probes, &claims);
            if new_slot == NOT_FOUND {
                atomicAdd(&counters[2], 1u);
            } else {
                atomicAdd(&counters[0], claims);
            }
        }
    }
    let slot = workgroupUniformLoad(&new_slot);
    if slot == NOT_FOUND {
        return;
    }
    for (var k = lane; k < params.words_per_slot; k += 64u) {
        new_data[slot * params.words_per_slot + k] = old_data[old * params.words_per_slot + k];
    }
}
