// Open-addressing hash table of 2-word keys (linear probing), lock-free with
// 32-bit CAS only. The first key word is claimed by CAS; the second is then
// set by CAS by whichever contender arrives first, so all threads agree on
// the slot's full key without ever waiting on another thread. A slot's data
// lives at the slot's index in the table's data buffers.
// The CPU twin keeps its map in a std HashMap (same keys, same contents); the GPU
// table layout is owned by src/map/hash_table.rs.
// Needs: voxel.wgsl, and a binding `table_keys: array<atomic<u32>>` (2 words per slot).


fn table_lookup(key: vec2<u32>, mask: u32, max_probes: u32) -> u32 {
    var slot = hash_key(key) & mask;
    for (var probe = 0u; probe < max_probes; probe++) {
        let k0 = atomicLoad(&table_keys[2u * slot]);
        if k0 == EMPTY_KEY {
            return NOT_FOUND;
        }
        if k0 == key.x && atomicLoad(&table_keys[2u * slot + 1u]) == key.y {
            return slot;
        }
        slot = (slot + 1u) & mask;
    }
    return NOT_FOUND;
}

// Compare-and-swap that retries spurious failures of the weak CAS.
fn cas_strong(index: u32, expected: u32, value: u32) -> u32 {
    for (var tries = 0u; tries < 64u; tries++) {
        let r = atomicCompareExchangeWeak(&table_keys[index], expected, value);
        if r.exchanged || r.old_value != expected {
            return r.old_value;
        }
    }
    return atomicLoad(&table_keys[index]);
}

// Slot of `key`, inserting it if absent; NOT_FOUND when max_probes is exceeded.
// *claims counts the empty slots this call took (each taken slot is counted
// by exactly one thread, so summing claims gives the number of used slots).
fn table_insert(key: vec2<u32>, mask: u32, max_probes: u32, claims: ptr<function, u32>) -> u32 {
    var slot = hash_key(key) & mask;
    for (var probe = 0u; probe < max_probes; probe++) {
        // Plain loads first: most keys already exist, and CAS is expensive under contention.
        let seen0 = atomicLoad(&table_keys[2u * slot]);
        if seen0 != EMPTY_KEY && seen0 != key.x {
            slot = (slot + 1u) & mask;
            continue;
        }
        if seen0 == key.x && atomicLoad(&table_keys[2u * slot + 1u]) == key.y {
            return slot;
        }
        let old0 = cas_strong(2u * slot, EMPTY_KEY, key.x);
        if old0 == EMPTY_KEY {
            *claims += 1u;
        }
        if old0 == EMPTY_KEY || old0 == key.x {
            // Whoever sets the second word first decides which key owns the slot.
            let old1 = cas_strong(2u * slot + 1u, EMPTY_KEY, key.y);
            if old1 == EMPTY_KEY || old1 == key.y {
                return slot;
            }
        }
        slot = (slot + 1u) & mask;
    }
    return NOT_FOUND;
}
