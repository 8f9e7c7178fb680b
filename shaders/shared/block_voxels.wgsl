// Atomic access to the block table's voxel words through the shard layout
// of block_shards.wgsl (occupancy_raycast.wgsl, info_gain.wgsl).
// Needs: block_shards.wgsl and the kernel's bindings `voxels`, `voxels1`,
// `voxels2`, `voxels3` (array<atomic<u32>>).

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
