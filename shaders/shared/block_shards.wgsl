// The block table's voxel words over BLOCK_SHARDS storage bindings: a table
// larger than the adapter's biggest binding is split into shards of equal
// power-of-two slot counts. Slot s lives in shard s >> shift at s & mask,
// where the shard's slot count is arrayLength(&voxels) / VOXELS_PER_BLOCK
// (shard 0 is always a full shard; unused shards are 16-byte placeholders
// that no slot maps to). A table of one shard takes the first branch only.
// The CPU side of the layout is GpuTable (src/map/hash_table.rs).
// Needs: the kernel's bindings `voxels`, `voxels1`, `voxels2`, `voxels3`
// (array<atomic<u32>>).

// log2 of the slots per shard.
fn shard_shift() -> u32 {
    return countTrailingZeros(arrayLength(&voxels) / VOXELS_PER_BLOCK);
}

// Index of voxel word i of block slot `slot` inside its shard.
fn shard_index(slot: u32, i: u32, shift: u32) -> u32 {
    return (slot & ((1u << shift) - 1u)) * VOXELS_PER_BLOCK + i;
}

// Voxel word i of block slot `slot`.
fn voxel_load(slot: u32, i: u32) -> u32 {
    let shift = shard_shift();
    let index = shard_index(slot, i, shift);
    switch slot >> shift {
        case 0u: { return atomicLoad(&voxels[index]); }
        case 1u: { return atomicLoad(&voxels1[index]); }
        case 2u: { return atomicLoad(&voxels2[index]); }
        default: { return atomicLoad(&voxels3[index]); }
    }
}

// Sets `bit` in voxel word i of block slot `slot` (loads first: most bits are set already).
fn voxel_set_bit(slot: u32, i: u32, bit: u32) {
    let shift = shard_shift();
    let index = shard_index(slot, i, shift);
    switch slot >> shift {
        case 0u: {
            if (atomicLoad(&voxels[index]) & bit) == 0u {
                atomicOr(&voxels[index], bit);
            }
        }
        case 1u: {
            if (atomicLoad(&voxels1[index]) & bit) == 0u {
                atomicOr(&voxels1[index], bit);
            }
        }
        case 2u: {
            if (atomicLoad(&voxels2[index]) & bit) == 0u {
                atomicOr(&voxels2[index], bit);
            }
        }
        default: {
            if (atomicLoad(&voxels3[index]) & bit) == 0u {
                atomicOr(&voxels3[index], bit);
            }
        }
    }
}
