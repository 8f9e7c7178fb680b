//! The constants the WGSL kernels and the Rust side share, written once.
//! Each is a Rust `const` here, and [`wgsl_prelude`] writes the same names
//! and values as WGSL `const` declarations in front of every kernel
//! (`KernelSource::full_source`), so a kernel that declared one itself would
//! fail to compile (WGSL forbids redeclaring a name).

/// Declares each constant in Rust and lists it for the WGSL prelude.
macro_rules! shared_constants {
    ($($(#[doc = $doc:literal])* $name:ident: $ty:ident = $value:expr;)*) => {
        $($(#[doc = $doc])* pub const $name: $ty = $value;)*

        /// Every shared constant as `(name, WGSL type, WGSL literal)`.
        pub fn all() -> Vec<(&'static str, &'static str, String)> {
            vec![$((stringify!($name), wgsl_type(stringify!($ty)), literal($name))),*]
        }
    };
}

trait WgslLiteral {
    fn wgsl(self) -> String;
}

/// Integer literals carry WGSL's type suffix.
macro_rules! suffixed {
    ($($ty:ty => $suffix:literal),*) => {
        $(impl WgslLiteral for $ty {
            fn wgsl(self) -> String {
                format!("{self}{}", $suffix)
            }
        })*
    };
}

suffixed!(u32 => "u", i32 => "i");

impl WgslLiteral for f32 {
    fn wgsl(self) -> String {
        // `{:?}` always writes a decimal point or exponent (16777000.0).
        format!("{self:?}")
    }
}

fn literal<T: WgslLiteral>(v: T) -> String {
    v.wgsl()
}

fn wgsl_type(rust: &str) -> &'static str {
    match rust {
        "u32" => "u32",
        "i32" => "i32",
        "f32" => "f32",
        other => panic!("no WGSL type for {other}"),
    }
}

shared_constants! {
    /// Voxel word: low 16 bits hold the log-odds (fixed point, biased).
    LOGODDS_MASK: u32 = 0xffff;
    /// Voxel word: observed at least once.
    VOXEL_OBSERVED: u32 = 0x1_0000;
    /// Voxel word: a ray of the current frame passed through.
    VOXEL_FRAME_MISS: u32 = 0x2_0000;
    /// Voxel word: a ray of the current frame ended here.
    VOXEL_FRAME_HIT: u32 = 0x4_0000;
    /// Voxels per 8³ block.
    VOXELS_PER_BLOCK: u32 = 512;
    /// Fixed-point units per voxel edge.
    FIXED_PER_VOXEL: i32 = 16;
    /// Block coordinates are biased by this into unsigned key words.
    KEY_BIAS: i32 = 1 << 20;
    /// Largest block coordinate magnitude a key holds.
    KEY_LIMIT: i32 = (1 << 20) - 2;
    /// An empty hash-table key word.
    EMPTY_KEY: u32 = u32::MAX;
    /// Largest fixed-point coordinate magnitude (below 2^24: exact in f32).
    FIXED_LIMIT: f32 = 16_777_000.0;
    /// `VoxelState` codes.
    STATE_UNKNOWN: u32 = 0;
    STATE_FREE: u32 = 1;
    STATE_OCCUPIED: u32 = 2;
    /// A hash lookup or insert that found no slot.
    NOT_FOUND: u32 = u32::MAX;
    /// Ray-end kinds (the `w` of a ray end: 1.0 hit, 2.0 free to range).
    RAY_KIND_HIT: u32 = 1;
    RAY_KIND_FREE: u32 = 2;
    /// Storage bindings the block table's voxel words may be split over
    /// (shared/block_shards.wgsl) when it exceeds the adapter's largest binding.
    BLOCK_SHARDS: u32 = 4;
    /// Words per P̃ entry in the point table.
    POINT_WORDS: u32 = 8;
    /// Set in a distinct end's second key word when the end is free to range.
    FREE_END_BIT: u32 = 0x8000_0000;
    /// Pixels one `map_from_depth` invocation walks down a column.
    COLUMN_RUN: u32 = 16;
    /// log2 of the block-slot window's edge.
    WINDOW_SHIFT: u32 = 6;
    /// Edge of the block-slot window around the sensor, in blocks.
    WINDOW_BLOCKS: i32 = 1 << WINDOW_SHIFT;
    /// Blocks the occupancy walk lists per batch.
    WALK_BLOCKS: u32 = 48;
    /// Raw answer of a nearest-occupied query with nothing in range.
    NO_OCCUPIED: u32 = u32::MAX;
    /// BVH traversal stack depth (the CPU twin uses the same).
    BVH_MAX_STACK: u32 = 64;
    /// A BVH ray that hit nothing.
    BVH_NO_HIT: u32 = u32::MAX;
    /// Table counters: slots used.
    COUNTER_USED: u32 = 0;
    /// Table counters: slots touched this frame (listed for the update pass).
    COUNTER_TOUCHED: u32 = 1;
    /// Table counters: inserts that exceeded the probe limit.
    COUNTER_OVERFLOW: u32 = 2;
    /// Table counters: rays outside the representable range.
    COUNTER_OUT_OF_RANGE: u32 = 3;
    /// Table counters: distinct (end voxel, kind) pairs listed this frame.
    COUNTER_UNIQUE_ENDS: u32 = 4;
    /// Counter words per table.
    COUNTERS: u32 = 8;
}

/// The WGSL declarations of every shared constant, one per line.
pub fn wgsl_prelude() -> String {
    let mut s = String::from("// ---- generated from src/gpu/constants.rs ----\n");
    for (name, ty, value) in all() {
        s.push_str(&format!("const {name}: {ty} = {value};\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prelude_writes_typed_literals() {
        let p = wgsl_prelude();
        assert!(p.contains("const VOXEL_OBSERVED: u32 = 65536u;"), "{p}");
        assert!(p.contains("const KEY_BIAS: i32 = 1048576i;"), "{p}");
        assert!(p.contains("const FIXED_LIMIT: f32 = 16777000.0;"), "{p}");
        assert!(p.contains("const EMPTY_KEY: u32 = 4294967295u;"), "{p}");
    }
}
