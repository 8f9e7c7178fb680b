// The block table's voxel words over BLOCK_SHARDS storage bindings: a table
// larger than the adapter's biggest binding is split into shards of equal
// power-of-two slot counts. Slot s lives in shard s >> shift at s & mask,
// where the shard's slot count is arrayLength(&voxels) / VOXELS_PER_BLOCK
// (shard 0 is always a full shard; unused shards are 16-byte placeholders
// that no slot maps to). A table of one shard takes the first branch only.
// The CPU side of the layout is GpuTable (src/map/hash_table.rs).
// Needs: the kernel's binding `voxels` (shard 0, atomic or plain words);
// block_voxels.wgsl reads and writes through this layout.

// log2 of the slots per shard.
fn shard_shift() -> u32 {
    return countTrailingZeros(arrayLength(&voxels) / VOXELS_PER_BLOCK);
}

// Index of voxel word i of block slot `slot` inside its shard.
fn shard_index(slot: u32, i: u32, shift: u32) -> u32 {
    return (slot & ((1u << shift) - 1u)) * VOXELS_PER_BLOCK + i;
}
