// Grows a hash table: re-inserts every key of the old table into a new one
// (twice the capacity), lists each old slot's new slot in `moved`, and with
// params.copy_data copies the slots' data words too. Used for both map
// tables: point slots (8 words) are copied here, voxel blocks (512 words) by
// the host with copy commands (src/map/hash_table.rs).
// The result is a table holding the same keys and data; slots differ, so all
// readouts are sorted by key.

struct RehashParams {
    old_capacity: u32,
    new_mask: u32,
    words_per_slot: u32,
    max_probes: u32,
    // nonzero: copy the data words here; zero: only list new slots in `moved`
    // (the host then copies big slots buffer to buffer, a memcpy on CPU adapters)
    copy_data: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: RehashParams;
@group(0) @binding(1) var<storage, read> old_keys: array<u32>;
@group(0) @binding(2) var<storage, read> old_data: array<u32>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> new_data: array<u32>;
// COUNTER_USED slots and COUNTER_OVERFLOW (the other counters are unused here)
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;
// New slot of each old slot (NOT_FOUND: empty or overflowed).
@group(0) @binding(6) var<storage, read_write> moved: array<u32>;

// New slot of each of the workgroup's 64 old slots (NOT_FOUND: empty or overflowed).
var<workgroup> new_slots: array<u32, 64>;

// One workgroup per 64 old slots: each lane re-inserts one key, then the
// workgroup copies the 64 slots' data words together (words_per_slot is a
// power of two, so word indices split by shifts, not divisions).
@compute @workgroup_size(64, 1, 1)
fn rehash(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    // local_invocation_id.x, not local_invocation_index: llvmpipe derives the
    // index from all three id components (integer divisions per SIMD lane).
    let lane = local.x;
    let first = (wg.x + wg.y * groups.x) * 64u;
    let old = first + lane;
    var slot = NOT_FOUND;
    if old < params.old_capacity && old_keys[2u * old] != EMPTY_KEY {
        let key = vec2<u32>(old_keys[2u * old], old_keys[2u * old + 1u]);
        var claims = 0u;
        slot = table_insert(key, params.new_mask, params.max_probes, &claims);
        if slot == NOT_FOUND {
            atomicAdd(&counters[COUNTER_OVERFLOW], 1u);
        } else {
            atomicAdd(&counters[COUNTER_USED], claims);
        }
    }
    if old < params.old_capacity {
        moved[old] = slot;
    }
    new_slots[lane] = slot;
    workgroupBarrier();
    if params.copy_data == 0u {
        return;
    }
    let w = params.words_per_slot;
    let shift = countTrailingZeros(w);
    for (var it = 0u; it < w; it++) {
        let idx = lane + 64u * it;
        let j = idx >> shift;
        let k = idx & (w - 1u);
        let to = new_slots[j];
        if to != NOT_FOUND {
            new_data[to * w + k] = old_data[(first + j) * w + k];
        }
    }
}
