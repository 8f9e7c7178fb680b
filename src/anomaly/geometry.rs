//! The point-cloud structure Δ-Net works on, built on the CPU for a batch of
//! chunks and shared by encoder and decoder (geometry only, never features):
//! per level, grid coordinates, the 27-neighbour table of the sparse
//! convolution, and for each serialization order the padded patch sequence;
//! between levels, the stride-2 pooling map.
//!
//! Chunks are concatenated (PTv3's "offset" batching); every index below is
//! global to the batch and no structure crosses chunks. Level 0 has one entry
//! per input point; level ℓ+1 has one per occupied cell of the level-ℓ grid
//! coarsened by 2.

use rustc_hash::FxHashMap as HashMap;

use glam::{IVec3, UVec3, Vec3};

use super::serialize::{Order, argsort};
use crate::geom::floor_ivec3;

/// Structure of one level.
#[derive(Clone, Debug)]
pub struct LevelGeometry {
    /// Points at this level.
    pub len: usize,
    /// Integer grid cell of each point (chunk-local, non-negative).
    pub grid: Vec<UVec3>,
    /// Chunk of each point.
    pub chunk: Vec<u32>,
    /// `[len × 27]` neighbour rows for the sparse convolution (offset
    /// (dx, dy, dz) ∈ {-1, 0, 1}³, x fastest); `len` marks an empty cell.
    pub neighbors: Vec<u32>,
    /// One patch sequence per serialization order.
    pub orders: Vec<OrderGeometry>,
}

/// Patches of one serialization order at one level.
#[derive(Clone, Debug)]
pub struct OrderGeometry {
    pub order: Order,
    /// `[patches × patch_size]` point indices: each chunk's points in curve
    /// order, padded to a whole number of patches by reusing its own points.
    pub padded: Vec<u32>,
    /// For each point, its (first) position in `padded`.
    pub inverse: Vec<u32>,
    pub patches: usize,
}

/// Stride-2 pooling from level ℓ (children) to ℓ+1 (parents).
#[derive(Clone, Debug)]
pub struct PoolGeometry {
    /// `[parents × width]` child indices; short rows repeat their first child
    /// (so a max over the row is exact).
    pub children: Vec<u32>,
    pub width: usize,
    /// Parent of each child.
    pub parent: Vec<u32>,
}

/// Everything Δ-Net needs about a batch besides the features.
#[derive(Clone, Debug)]
pub struct BatchGeometry {
    pub levels: Vec<LevelGeometry>,
    pub pools: Vec<PoolGeometry>,
    pub patch_size: usize,
    pub chunks: usize,
}

/// Grid cells of chunk-local points. The chunk frame puts a voxel centre at
/// the origin (see data.rs), so cell `floor(p / s + 0.5)` is the map voxel the
/// point came from; cells are shifted to start at 0.
pub fn grid_coords(points: &[Vec3], grid_size_m: f32) -> Vec<UVec3> {
    let cells: Vec<IVec3> = points
        .iter()
        .map(|p| floor_ivec3(*p / grid_size_m + 0.5))
        .collect();
    let min = cells.iter().fold(IVec3::MAX, |a, c| a.min(*c));
    cells.iter().map(|c| (*c - min).as_uvec3()).collect()
}

/// Builds the geometry of a batch. `chunk_grids[c]` are chunk c's level-0
/// grid cells; `levels` ≥ 1; `orders` is the cycle of serialization orders.
pub fn build_geometry(
    chunk_grids: &[Vec<UVec3>],
    levels: usize,
    patch_size: usize,
    orders: &[Order],
) -> BatchGeometry {
    assert!(levels >= 1 && patch_size >= 1 && !orders.is_empty());
    let mut grid: Vec<UVec3> = Vec::new();
    let mut chunk: Vec<u32> = Vec::new();
    for (c, g) in chunk_grids.iter().enumerate() {
        grid.extend_from_slice(g);
        chunk.extend(std::iter::repeat_n(c as u32, g.len()));
    }
    let mut out = BatchGeometry {
        levels: Vec::new(),
        pools: Vec::new(),
        patch_size,
        chunks: chunk_grids.len(),
    };
    for l in 0..levels {
        out.levels
            .push(level(&grid, &chunk, chunk_grids.len(), patch_size, orders));
        if l + 1 < levels {
            let (pool, pgrid, pchunk) = pool(&grid, &chunk);
            out.pools.push(pool);
            grid = pgrid;
            chunk = pchunk;
        }
    }
    out
}

fn level(
    grid: &[UVec3],
    chunk: &[u32],
    chunks: usize,
    k: usize,
    orders: &[Order],
) -> LevelGeometry {
    let n = grid.len();
    // Cell → first point with that cell, per chunk.
    let mut cells: HashMap<(u32, UVec3), u32> =
        HashMap::with_capacity_and_hasher(n, Default::default());
    for i in 0..n {
        cells.entry((chunk[i], grid[i])).or_insert(i as u32);
    }
    let mut neighbors = Vec::with_capacity(n * 27);
    for i in 0..n {
        let g = grid[i].as_ivec3();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let c = g + IVec3::new(dx, dy, dz);
                    let idx = if c.cmplt(IVec3::ZERO).any() {
                        n as u32
                    } else {
                        *cells.get(&(chunk[i], c.as_uvec3())).unwrap_or(&(n as u32))
                    };
                    neighbors.push(idx);
                }
            }
        }
    }
    // Points of each chunk, for per-chunk patches.
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); chunks];
    for i in 0..n {
        members[chunk[i] as usize].push(i as u32);
    }
    let orders = orders
        .iter()
        .map(|&order| {
            let mut padded = Vec::new();
            let mut inverse = vec![0u32; n];
            for m in &members {
                if m.is_empty() {
                    continue;
                }
                let codes: Vec<u64> = m.iter().map(|&i| order.code(grid[i as usize])).collect();
                let sorted: Vec<u32> = argsort(&codes).into_iter().map(|j| m[j as usize]).collect();
                let base = padded.len();
                for (pos, &i) in sorted.iter().enumerate() {
                    inverse[i as usize] = (base + pos) as u32;
                }
                let len = sorted.len().div_ceil(k) * k;
                for j in 0..len {
                    // Pad the last patch with the points just before it (or cycle a short chunk).
                    let src = if j < sorted.len() {
                        j
                    } else if j >= k {
                        j - k
                    } else {
                        j % sorted.len()
                    };
                    padded.push(sorted[src]);
                }
            }
            let patches = padded.len() / k;
            OrderGeometry {
                order,
                padded,
                inverse,
                patches,
            }
        })
        .collect();
    LevelGeometry {
        len: n,
        grid: grid.to_vec(),
        chunk: chunk.to_vec(),
        neighbors,
        orders,
    }
}

/// Groups points by their parent cell (grid / 2), in z-order of the parents.
fn pool(grid: &[UVec3], chunk: &[u32]) -> (PoolGeometry, Vec<UVec3>, Vec<u32>) {
    let n = grid.len();
    // Sorting children by (chunk, z-code) makes each parent's children contiguous.
    let codes: Vec<u64> = (0..n)
        .map(|i| ((chunk[i] as u64) << 48) | super::serialize::z_order(grid[i]))
        .collect();
    let sorted = argsort(&codes);
    let mut groups: Vec<Vec<u32>> = Vec::new();
    let mut pgrid = Vec::new();
    let mut pchunk = Vec::new();
    let mut parent = vec![0u32; n];
    let mut last: Option<u64> = None;
    for &i in &sorted {
        let key = codes[i as usize] >> 3; // drops the child bit of each axis: the parent cell
        if last != Some(key) {
            last = Some(key);
            groups.push(Vec::new());
            pgrid.push(grid[i as usize] / 2);
            pchunk.push(chunk[i as usize]);
        }
        parent[i as usize] = (groups.len() - 1) as u32;
        groups.last_mut().unwrap().push(i);
    }
    let width = groups.iter().map(|g| g.len()).max().unwrap_or(1);
    let mut children = Vec::with_capacity(groups.len() * width);
    for g in &groups {
        for j in 0..width {
            children.push(*g.get(j).unwrap_or(&g[0]));
        }
    }
    (
        PoolGeometry {
            children,
            width,
            parent,
        },
        pgrid,
        pchunk,
    )
}

/// A chunk's frame: origin at the centre of the voxel of the chunk's
/// centre point, then `quarter_turns` turns about +Z and, when `mirror`, x
/// negated (the training augmentation; scoring uses none unless asked for
/// test-time augmentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChunkFrame {
    /// World frame, metres.
    pub origin: Vec3,
    pub quarter_turns: u32,
    pub mirror: bool,
}

impl ChunkFrame {
    pub fn new(center: Vec3, voxel_m: f32, quarter_turns: u32, mirror: bool) -> Self {
        Self {
            origin: ((center / voxel_m).floor() + 0.5) * voxel_m,
            quarter_turns,
            mirror,
        }
    }

    /// A world direction (or difference of points) in the chunk frame.
    pub fn direction(&self, world: Vec3) -> Vec3 {
        let mut d = world;
        for _ in 0..self.quarter_turns % 4 {
            d = Vec3::new(-d.y, d.x, d.z);
        }
        if self.mirror {
            d.x = -d.x;
        }
        d
    }

    /// World points in the chunk frame.
    pub fn points(&self, world: &[Vec3]) -> Vec<Vec3> {
        world
            .iter()
            .map(|p| self.direction(*p - self.origin))
            .collect()
    }
}

/// Moves world points into a chunk frame centred on `center`'s voxel centre.
pub fn to_chunk_frame(
    points: &[Vec3],
    center: Vec3,
    voxel_m: f32,
    quarter_turns: u32,
    mirror: bool,
) -> Vec<Vec3> {
    ChunkFrame::new(center, voxel_m, quarter_turns, mirror).points(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, seed: u64) -> Vec<UVec3> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                UVec3::new(
                    (s >> 20) as u32 % 40,
                    (s >> 30) as u32 % 40,
                    (s >> 40) as u32 % 12,
                )
            })
            .collect()
    }

    #[test]
    fn pooling_groups_children_by_parent_cell_within_chunks() {
        let chunks = vec![cloud(500, 1), cloud(300, 2)];
        let g = build_geometry(&chunks, 3, 16, &Order::ALL);
        for (l, pool) in g.pools.iter().enumerate() {
            let (child, par) = (&g.levels[l], &g.levels[l + 1]);
            assert_eq!(pool.parent.len(), child.len);
            assert_eq!(pool.children.len(), par.len * pool.width);
            for i in 0..child.len {
                let p = pool.parent[i] as usize;
                assert_eq!(
                    child.grid[i] / 2,
                    par.grid[p],
                    "child in the wrong parent cell"
                );
                assert_eq!(child.chunk[i], par.chunk[p], "pooling crossed chunks");
                assert!(pool.children[p * pool.width..(p + 1) * pool.width].contains(&(i as u32)));
            }
            // Unpooling (parent lookup) of pooled rows gives back each child's own parent.
            for p in 0..par.len {
                for &c in &pool.children[p * pool.width..(p + 1) * pool.width] {
                    assert_eq!(pool.parent[c as usize] as usize, p);
                }
            }
            // Distinct child cells: at most 8 children per parent above level 0.
            if l > 0 {
                assert!(
                    pool.width <= 8,
                    "level {l} parent with {} children",
                    pool.width
                );
            }
        }
    }

    #[test]
    fn patches_cover_each_chunk_in_curve_order_and_invert() {
        let chunks = vec![cloud(100, 3), cloud(37, 4), cloud(5, 5)];
        let g = build_geometry(&chunks, 1, 16, &Order::ALL);
        let lvl = &g.levels[0];
        for o in &lvl.orders {
            assert_eq!(o.padded.len(), o.patches * 16);
            for i in 0..lvl.len {
                assert_eq!(o.padded[o.inverse[i] as usize] as usize, i);
            }
            for patch in o.padded.chunks(16) {
                let c = lvl.chunk[patch[0] as usize];
                assert!(
                    patch.iter().all(|&i| lvl.chunk[i as usize] == c),
                    "patch crosses chunks"
                );
            }
            // Within a chunk the sequence is sorted by the curve code.
            let seq: Vec<u64> = o.padded[..100]
                .iter()
                .map(|&i| o.order.code(lvl.grid[i as usize]))
                .collect();
            assert!(seq.windows(2).all(|w| w[0] <= w[1]));
        }
        // 100 + 37 + 5 points → 7 + 3 + 1 patches of 16.
        assert_eq!(lvl.orders[0].patches, 7 + 3 + 1);
    }

    #[test]
    fn directions_turn_and_mirror_as_differences_of_points_do() {
        let a = Vec3::new(1.3, -0.4, 2.0);
        let b = Vec3::new(-0.2, 0.9, 1.1);
        for turns in 0..5 {
            for mirror in [false, true] {
                let f = ChunkFrame::new(Vec3::new(0.7, 0.3, 1.0), 0.05, turns, mirror);
                let p = f.points(&[a, b]);
                let d = f.direction(a - b);
                assert!((p[0] - p[1] - d).length() < 1e-5, "{turns} {mirror}");
                assert!((d.length() - (a - b).length()).abs() < 1e-5);
            }
        }
        // A mirror flips handedness; turns alone do not.
        let f = ChunkFrame::new(Vec3::ZERO, 0.05, 1, true);
        let (x, y, z) = (
            f.direction(Vec3::X),
            f.direction(Vec3::Y),
            f.direction(Vec3::Z),
        );
        assert!(x.cross(y).dot(z) < 0.0);
    }

    #[test]
    fn neighbour_table_matches_a_dense_search() {
        let chunks = vec![cloud(200, 6)];
        let g = build_geometry(&chunks, 1, 8, &[Order::Z]);
        let lvl = &g.levels[0];
        for i in 0..lvl.len {
            for k in 0..27 {
                let off = IVec3::new(k as i32 % 3 - 1, (k as i32 / 3) % 3 - 1, k as i32 / 9 - 1);
                let want = lvl.grid[i].as_ivec3() + off;
                let first = (0..lvl.len).find(|&j| lvl.grid[j].as_ivec3() == want);
                let got = lvl.neighbors[i * 27 + k] as usize;
                assert_eq!(first.unwrap_or(lvl.len), got);
            }
        }
    }
}
