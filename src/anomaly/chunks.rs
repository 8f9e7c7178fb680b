//! P̃ → anomaly scores: cut the point store into chunks, run Δ-Net on them
//! in batches, give each point a |Δ|, and min-max normalise over P̃ to
//! s ∈ [0, 1]. Two chunkings ([`Chunking`]), both deterministic and shaped
//! like the training chunks (about `chunk_points` points around a centre
//! point, members within 2 × `cell_m` of it, so a chunk never bridges
//! separate parts of the map). Both start from a fixed world grid of
//! `cell_m` cubes split octree-wise until a leaf holds at most half a chunk;
//! because the grid is fixed, an unchanged region keeps its chunks as the
//! map grows elsewhere, which is what makes the reuse rule below effective.
//!
//! **Overlapping** (the default, the paper's rule): each leaf not yet
//! covered by an earlier chunk gets the chunk of the `chunk_points` nearest
//! neighbours of its point nearest its centroid (points still uncovered,
//! rare, start chunks of their own); a point's |Δ| is its largest over the
//! chunks it belongs to. At a chunk's outer edge points have lost their
//! neighbours and Δ-Net moves them, and the largest-over-chunks rule lets
//! those edge values win: straight lines of high score where chunks are cut.
//!
//! **Tiled**: sibling octants are merged back while they fit in half a
//! chunk, and each leaf is the *core* of one chunk, which adds the nearest
//! other points of its centre (the core point nearest the leaf's middle) as
//! context. A point is scored only by the chunk whose core holds it: no
//! seams, and every point is scored once.
//!
//! **Reuse rule** (the paper's "skip re-processing low-anomaly
//! neighbourhoods"): a chunk is identified by its centre voxel
//! (overlapping) or its tile. Its previous result is reused if its member
//! positions are identical to the last call (lossless: same input, same
//! output); or if its member voxels are the same and no member moved
//! farther than `reuse_tolerance_m` from the positions that result was
//! computed on (re-observation drift); or if only its outer part changed
//! (same core: identical positions for an overlapping chunk's nearest
//! `core_fraction`, within the tolerance for a tile) and its largest |Δ| was
//! below `reuse_below` × the previous call's largest |Δ|. Reuse looks at
//! positions only: for a model with view-direction input a re-observation
//! that moves a point's mean sensor position but not the point itself keeps
//! the cached result (the direction drifts slowly as returns average).

use rustc_hash::FxHashMap as HashMap;
use std::hash::{Hash, Hasher};

use glam::{IVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::backend::ModelDevice;
use super::delta_net::{ChunkInput, DeltaNet, GeometryTensors, input_tensor};
use super::geometry::{ChunkFrame, build_geometry, grid_coords};
use super::serialize::Order;
use super::weights::ModelMeta;
use crate::error::Result;
use crate::geom::floor_ivec3;
use crate::map::SurfacePoint;

/// Inference settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreConfig {
    /// How P̃ is cut into chunks and which chunk scores a point.
    pub chunking: Chunking,
    pub chunk_points: usize,
    /// Overlapping chunks: the nearest fraction of a chunk's members that
    /// the reuse rule treats as its core.
    pub core_fraction: f32,
    /// Edge of the world grid that places chunk centres, metres.
    pub cell_m: f32,
    /// Chunks per network call.
    pub batch: usize,
    /// Network calls run at once, each on its own thread with its own handle
    /// on the (shared) weights. Burn flex spreads one call over both cores
    /// of the CI machine at 77 % efficiency (`scage profile delta-net` with
    /// RAYON_NUM_THREADS=1 vs 2); two calls at once keep the cores busy
    /// through a call's serial parts. The results do not depend on it
    /// (tested).
    pub parallel_calls: usize,
    /// Reuse a chunk's previous result when only its context changed and
    /// its largest |Δ| was below this fraction of the last call's largest.
    pub reuse_below: f32,
    /// Reuse a chunk's previous result when it has the same member voxels
    /// and no member moved farther than this from the positions that result
    /// was computed on, metres (`None`: only identical positions). A
    /// re-observed voxel's mean return drifts by a few millimetres per frame
    /// as observations accumulate; rerunning Δ-Net for that drift is most of
    /// an episode's scoring. The drift is measured against the positions
    /// the cached result was computed from, so the error cannot accumulate
    /// past this bound.
    pub reuse_tolerance_m: Option<f32>,
    /// Before min-max normalisation, replace each point's |Δ| by the mean
    /// over the P̃ points within this radius, metres ([`smooth_over_neighbours`];
    /// `None`: the paper's score, the default). On noisy depth the largest
    /// |Δ| sit on scattered points of the noise layer, so after min-max the
    /// few points above τ form no cluster and SCAGE* stops (docs/benchmarks.md).
    pub smooth_radius_m: Option<f32>,
    /// How |Δ| becomes the score that τ thresholds.
    pub normalisation: Normalisation,
    /// Test-time augmentation (beyond the paper): run each chunk in this
    /// many of the 8 frames training draws from (quarter turns about +Z,
    /// then the same mirrored; [`augmentation_frame`]) and take a point's
    /// |Δ| as the mean over them. 1 (the default) is the paper's single
    /// pass; k costs k times the network work.
    pub augmentations: usize,
    /// Overlapping chunks: how a point's |Δ| from the chunks it is in
    /// becomes one value (tiled chunks score each point once).
    pub combine: Combine,
}

/// How an overlapping chunking combines a point's |Δ| over the chunks it is
/// a member of. A member's *depth* in a chunk is its rank among the chunk's
/// members (nearest the centre first) over their number, in [0, 1): near 0
/// in the middle, near 1 at the outer edge, where the point has lost its
/// neighbours and Δ-Net moves it (chunk seams).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Combine {
    /// The largest |Δ| (the paper's rule; seams where chunks are cut).
    #[default]
    Max,
    /// The |Δ| from the chunk in which the point lies deepest (ties: the
    /// largest of them), so an edge value never wins over an interior one.
    Interior,
    /// The mean weighted by 1 − depth: edge values count little.
    Weighted,
}

/// The depth ([`Combine`]) of the member at `rank` (nearest the centre
/// first) among a chunk's `members`: scoring and the depth-weighted
/// training loss share this one definition.
pub fn member_depth(rank: usize, members: usize) -> f32 {
    rank as f32 / members as f32
}

/// Per point, the running combination of its |Δ| over chunks ([`Combine`]).
/// Order independent: the result does not depend on the order chunks are
/// added in (up to float rounding of the weighted sum).
pub struct Combiner {
    combine: Combine,
    value: Vec<f32>,
    /// Interior: the smallest depth so far. Weighted: the sum of weights.
    key: Vec<f32>,
}

impl Combiner {
    /// A combination for `n` points, none scored yet.
    pub fn new(combine: Combine, n: usize) -> Self {
        let key = match combine {
            Combine::Interior => f32::INFINITY,
            Combine::Max | Combine::Weighted => 0.0,
        };
        Self {
            combine,
            value: vec![0.0; n],
            key: vec![key; n],
        }
    }

    /// Adds `raw` |Δ| of point `m` at `depth` in one chunk.
    pub fn add(&mut self, m: usize, raw: f32, depth: f32) {
        let (v, k) = (&mut self.value[m], &mut self.key[m]);
        match self.combine {
            Combine::Max => *v = v.max(raw),
            Combine::Interior => {
                if depth < *k || (depth == *k && raw > *v) {
                    (*v, *k) = (raw, depth);
                }
            }
            Combine::Weighted => {
                let w = 1.0 - depth;
                *v += w * raw;
                *k += w;
            }
        }
    }

    /// The combined |Δ| per point (0 for a point no chunk scored).
    pub fn finish(self) -> Vec<f32> {
        match self.combine {
            Combine::Max | Combine::Interior => self.value,
            Combine::Weighted => self
                .value
                .iter()
                .zip(&self.key)
                .map(|(v, w)| if *w > 0.0 { v / w } else { 0.0 })
                .collect(),
        }
    }
}

/// Most test-time augmentations: 4 quarter turns × mirror or not.
pub const MAX_AUGMENTATIONS: usize = 8;

/// Quarter turns and mirror of test-time augmentation `i` (0: the identity).
pub fn augmentation_frame(i: usize) -> (u32, bool) {
    ((i % 4) as u32, i >= 4)
}

/// How raw |Δ| (metres) becomes the score s ∈ [0, 1] that τ thresholds.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Normalisation {
    /// The paper's: min-max over P̃, so the strongest response is always 1
    /// and clusters clear τ even where the map is complete.
    #[default]
    MinMax,
    /// `min(1, |Δ| / (2·q))` with `q` the weights' 99th percentile of |Δ|
    /// on complete-surface chunks (`ModelMeta::complete_q99_m`): τ = 0.5
    /// keeps what is larger than all but 1 % of |Δ| on complete surface,
    /// so a complete map has (almost) no anomalies.
    Calibrated,
}

/// `raw` as scores in [0, 1] by `normalisation`; `complete_q99_m` is needed
/// for [`Normalisation::Calibrated`] (an error names the missing field).
pub fn normalise(
    raw: &[f32],
    normalisation: Normalisation,
    complete_q99_m: Option<f32>,
) -> Result<Vec<f32>> {
    match normalisation {
        Normalisation::MinMax => {
            let (lo, hi) = raw
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            let span = hi - lo;
            Ok(raw
                .iter()
                .map(|v| if span > 0.0 { (v - lo) / span } else { 0.0 })
                .collect())
        }
        Normalisation::Calibrated => {
            let q = complete_q99_m.filter(|q| q.is_finite() && *q > 0.0).ok_or_else(|| {
                crate::error::Error::invalid(
                    "complete_q99_m",
                    "--normalisation calibrated needs weights whose sidecar JSON has a positive \
                     complete_q99_m (weights trained by this version, or `scage calibrate`)",
                )
            })?;
            Ok(raw
                .iter()
                .map(|v| (v / (2.0 * q)).clamp(0.0, 1.0))
                .collect())
        }
    }
}

impl Default for ScoreConfig {
    fn default() -> Self {
        Self {
            chunking: Chunking::Overlapping,
            chunk_points: 4096,
            core_fraction: 0.5,
            cell_m: 2.0,
            batch: 4,
            parallel_calls: 2,
            reuse_below: 0.3,
            reuse_tolerance_m: Some(REUSE_TOLERANCE_M),
            smooth_radius_m: None,
            normalisation: Normalisation::MinMax,
            augmentations: 1,
            combine: Combine::Max,
        }
    }
}

/// Mean of `values` over the points of `positions` within `radius_m` of
/// each point (itself included), in the order of `positions`.
pub fn smooth_over_neighbours(positions: &[Vec3], values: &[f32], radius_m: f32) -> Vec<f32> {
    if positions.is_empty() {
        return Vec::new();
    }
    let arr: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    arr.iter()
        .map(|p| {
            let near = tree
                .query(p)
                .within::<SquaredEuclidean<f32>>(radius_m * radius_m)
                .unsorted()
                .execute();
            let sum: f64 = near
                .iter()
                .map(|n| f64::from(values[n.item as usize]))
                .sum();
            (sum / near.len().max(1) as f64) as f32
        })
        .collect()
}

/// How P̃ is cut into chunks (module docs).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Chunking {
    /// Nearest-neighbour chunks around grid-leaf centres, overlapping; a
    /// point's |Δ| is its largest over the chunks it is in (the paper's
    /// rule). The default: with the `tiny` weights it explores proc-dev
    /// better than `tiled` (docs/benchmarks.md), though its chunk edges
    /// draw seams.
    #[default]
    Overlapping,
    /// Chunks whose cores tile P̃; a point's |Δ| comes from the chunk whose
    /// core holds it. No seams.
    Tiled,
}

/// Default [`ScoreConfig::reuse_tolerance_m`]: a tenth of a 5 cm voxel (set
/// by hand from the drift of re-observed voxels; its effect on episodes is
/// measured in docs/performance.md, not tuned on proc-10).
pub const REUSE_TOLERANCE_M: f32 = 0.005;

/// Scores of one call, aligned with the input points.
#[derive(Clone, Debug, Default)]
pub struct AnomalyScores {
    /// |Δ| per point, combined over its chunks (`ScoreConfig::combine`), metres.
    pub raw: Vec<f32>,
    /// `raw` normalised ([`ScoreConfig::normalisation`]), in [0, 1].
    pub score: Vec<f32>,
    pub chunks: usize,
    pub chunks_run: usize,
    pub chunks_reused: usize,
    /// Chunks run because no chunk had that identity (centre voxel, or
    /// tile) in the last call; the others that ran had a cached result whose
    /// members changed.
    pub chunks_new_key: usize,
}

/// A chunk's identity from one call to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum ChunkKey {
    /// Overlapping chunks: the centre's voxel.
    Centre(IVec3),
    Tile(TileId),
}

#[derive(Clone, Debug)]
struct CachedChunk {
    /// Hash of all member positions.
    signature: u64,
    /// Hash of the member voxels (in member order).
    voxel_signature: u64,
    /// Hash of the core members' voxels, and the core's size.
    core_voxel_signature: u64,
    core_len: usize,
    /// Member positions the values were computed from.
    positions: Vec<Vec3>,
    /// Scored members' voxels, their |Δ| (metres) and depth ([`Combine`]).
    values: Vec<(IVec3, f32, f32)>,
    max_raw: f32,
}

/// A cell of the chunking grid: a `cell_m` cube of the fixed world grid,
/// or one of its octants (recursively) where the cube holds too many points.
/// Its identity survives as the map grows elsewhere, so a chunk can be
/// recognised from one call to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TileId {
    /// Grid cube, in `cell_m` units.
    pub cell: IVec3,
    /// Octant path inside the cube: 1, then one octal digit per split.
    pub path: u32,
}

/// A chunk of the point store: the points of one tile (its *core*, which the
/// chunk scores) and, around them, the nearest other points (the context
/// that makes the core look as it would inside a training chunk).
///
/// An overlapping chunk ([`Chunking::Overlapping`]) has no tile; its members
/// are the nearest neighbours of its centre, nearest first, and its core is
/// the nearest `core_fraction` of them (used only by the reuse rule).
#[derive(Clone, Debug)]
pub struct Chunk {
    pub tile: Option<TileId>,
    /// The chunk frame's origin and the point members are gathered around
    /// (tiled: the core point nearest the leaf's middle).
    pub center: usize,
    /// Core first, then context, each nearest the centre first.
    pub members: Vec<usize>,
    /// Number of leading `members` that are the core.
    pub core: usize,
}

impl Chunk {
    /// The points this chunk scores.
    pub fn core_members(&self) -> &[usize] {
        &self.members[..self.core]
    }
}

/// A grid leaf: its identity, box and points. A leaf is a cube of the
/// grid, one of its octants, or a run of consecutive sibling octants that
/// together hold at most `max_points` (an octree split of a cube that holds
/// a little too many points would otherwise leave eight small leaves, and
/// every leaf costs a whole chunk).
struct Leaf {
    id: TileId,
    lo: Vec3,
    size: f32,
    /// Sum of the centres of the octants in the leaf, and their number: the
    /// chunk's centre is the point nearest their mean.
    anchor_sum: Vec3,
    parts: u32,
    members: Vec<usize>,
}

impl Leaf {
    fn anchor(&self) -> Vec3 {
        self.anchor_sum / self.parts as f32
    }
}

/// Grid leaves: points bucketed into `cell_m` cubes, split octree-wise
/// until at most `max_points` each (sibling octants merged, see [`Leaf`]);
/// sorted by cell and octant path.
fn grid_leaves(
    positions: &[Vec3],
    cell_m: f32,
    max_points: usize,
    merge_siblings: bool,
) -> Vec<Leaf> {
    let mut cells: std::collections::BTreeMap<[i32; 3], Vec<usize>> =
        std::collections::BTreeMap::new();
    for (i, p) in positions.iter().enumerate() {
        cells
            .entry(floor_ivec3(*p / cell_m).to_array())
            .or_default()
            .push(i);
    }
    let mut leaves = Vec::new();
    for (key, members) in cells {
        let cell = IVec3::from_array(key);
        let lo = cell.as_vec3() * cell_m;
        let root = Leaf {
            id: TileId { cell, path: 1 },
            lo,
            size: cell_m,
            anchor_sum: lo + Vec3::splat(cell_m / 2.0),
            parts: 1,
            members,
        };
        split_leaf(
            positions,
            root,
            max_points.max(1),
            merge_siblings,
            0,
            &mut leaves,
        );
    }
    leaves
}

fn split_leaf(
    positions: &[Vec3],
    leaf: Leaf,
    max_points: usize,
    merge_siblings: bool,
    depth: u32,
    out: &mut Vec<Leaf>,
) {
    // Depth 8 of a 2 m cube is 8 mm, below any voxel size: never reached
    // with one point per voxel; the bound only guards degenerate input.
    if leaf.members.len() <= max_points || depth >= 8 {
        out.push(leaf);
        return;
    }
    let half = leaf.size / 2.0;
    let mid = leaf.lo + Vec3::splat(half);
    let mut octants: [Vec<usize>; 8] = Default::default();
    for m in leaf.members {
        let p = positions[m];
        let o = (p.x >= mid.x) as usize
            | ((p.y >= mid.y) as usize) << 1
            | ((p.z >= mid.z) as usize) << 2;
        octants[o].push(m);
    }
    let mut group: Option<Leaf> = None;
    for (o, part) in octants.into_iter().enumerate() {
        if part.is_empty() {
            continue;
        }
        let lo = leaf.lo
            + Vec3::new((o & 1) as f32, ((o >> 1) & 1) as f32, ((o >> 2) & 1) as f32) * half;
        let child = Leaf {
            id: TileId {
                cell: leaf.id.cell,
                path: leaf.id.path * 8 + o as u32,
            },
            lo,
            size: half,
            anchor_sum: lo + Vec3::splat(half / 2.0),
            parts: 1,
            members: part,
        };
        if child.members.len() > max_points {
            out.extend(group.take());
            split_leaf(positions, child, max_points, merge_siblings, depth + 1, out);
        } else if !merge_siblings {
            out.push(child);
        } else {
            match &mut group {
                Some(g) if g.members.len() + child.members.len() <= max_points => {
                    g.members.extend(child.members);
                    g.anchor_sum += child.anchor_sum;
                    g.parts += 1;
                }
                _ => {
                    out.extend(group.take());
                    group = Some(child);
                }
            }
        }
    }
    out.extend(group);
}

/// Nearest-neighbour queries both chunkings share: a point's neighbours
/// within 2 cells (so a chunk never bridges separate parts of the map; a
/// small far region gets a small chunk), nearest first, distance ties broken
/// by position so a chunk's members do not depend on how the tree split
/// far-away points.
struct Neighbours {
    arr: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
    /// A few more than a chunk (callers skip some, e.g. core points).
    query_n: std::num::NonZero<usize>,
    max_d2: f32,
}

impl Neighbours {
    /// `None` for no points.
    fn new(positions: &[Vec3], n: usize, cell_m: f32) -> Option<Self> {
        if positions.is_empty() {
            return None;
        }
        let arr: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
        let query_n = std::num::NonZero::new((n + 64).min(positions.len())).expect("n >= 1");
        Some(Self {
            arr,
            tree,
            query_n,
            max_d2: (2.0 * cell_m).powi(2),
        })
    }

    /// Orders `(squared distance, index)` pairs nearest first, ties by position.
    fn nearest_first(&self, a: &(f32, usize), b: &(f32, usize)) -> std::cmp::Ordering {
        a.0.total_cmp(&b.0).then_with(|| {
            self.arr[a.1]
                .map(f32::to_bits)
                .cmp(&self.arr[b.1].map(f32::to_bits))
        })
    }

    /// The `query_n` nearest points of point `center` within reach, nearest first.
    fn of(&self, center: usize) -> Vec<(f32, usize)> {
        let mut near: Vec<(f32, usize)> = self
            .tree
            .query(&self.arr[center])
            .nearest_n::<SquaredEuclidean<f32>>(self.query_n)
            .execute()
            .into_iter()
            .map(|r| (r.distance, r.item as usize))
            .filter(|&(d2, _)| d2 <= self.max_d2)
            .collect();
        near.sort_by(|a, b| self.nearest_first(a, b));
        near
    }
}

/// Splits `positions` into chunks whose cores tile them: every point is in
/// the core of exactly one chunk (see the module docs). A chunk has
/// `chunk_points` members where the map has that many within reach, or its
/// whole core if that is larger (degenerate input only).
pub fn tiled_chunks(positions: &[Vec3], chunk_points: usize, cell_m: f32) -> Vec<Chunk> {
    let n = chunk_points.min(positions.len()).max(1);
    let Some(neighbours) = Neighbours::new(positions, n, cell_m) else {
        return Vec::new();
    };
    let mut chunks = Vec::new();
    let mut in_core = vec![false; positions.len()];
    for leaf in grid_leaves(positions, cell_m, (n / 2).max(1), true) {
        let mid = leaf.anchor();
        let center = *leaf
            .members
            .iter()
            .min_by(|&&a, &&b| {
                positions[a]
                    .distance_squared(mid)
                    .total_cmp(&positions[b].distance_squared(mid))
                    .then(a.cmp(&b))
            })
            .expect("leaves are non-empty");
        let c = positions[center];
        let mut core: Vec<(f32, usize)> = leaf
            .members
            .iter()
            .map(|&m| (positions[m].distance_squared(c), m))
            .collect();
        core.sort_by(|a, b| neighbours.nearest_first(a, b));
        for &(_, m) in &core {
            in_core[m] = true;
        }
        let context = neighbours
            .of(center)
            .into_iter()
            .filter(|&(_, i)| !in_core[i]);
        let core_len = core.len();
        let members: Vec<usize> = core
            .into_iter()
            .chain(context.take(n.saturating_sub(core_len)))
            .map(|(_, i)| i)
            .collect();
        for &m in &members[..core_len] {
            in_core[m] = false;
        }
        chunks.push(Chunk {
            tile: Some(leaf.id),
            center,
            members,
            core: core_len,
        });
    }
    chunks
}

/// Splits `positions` (in voxel order) into overlapping chunks of the
/// `chunk_points` nearest neighbours of their centres (see the module docs);
/// every point is a member of at least one chunk; the nearest
/// `core_fraction` of a chunk's members are its core (for the reuse rule).
pub fn overlapping_chunks(
    positions: &[Vec3],
    chunk_points: usize,
    cell_m: f32,
    core_fraction: f32,
) -> Vec<Chunk> {
    let n = chunk_points.min(positions.len()).max(1);
    let Some(neighbours) = Neighbours::new(positions, n, cell_m) else {
        return Vec::new();
    };
    let mut covered = vec![false; positions.len()];
    let mut chunks = Vec::new();
    let add = |center: usize, covered: &mut Vec<bool>, chunks: &mut Vec<Chunk>| {
        let members: Vec<usize> = neighbours
            .of(center)
            .into_iter()
            .take(n)
            .map(|(_, i)| i)
            .collect();
        for &m in &members {
            covered[m] = true;
        }
        covered[center] = true;
        let core = ((members.len() as f32 * core_fraction).ceil() as usize).clamp(1, members.len());
        chunks.push(Chunk {
            tile: None,
            center,
            members,
            core,
        });
    };
    for leaf in grid_leaves(positions, cell_m, n / 2, false) {
        let leaf = leaf.members;
        if leaf.iter().all(|&i| covered[i]) {
            continue;
        }
        let centroid = leaf.iter().map(|&i| positions[i]).sum::<Vec3>() / leaf.len() as f32;
        let center = *leaf
            .iter()
            .min_by(|&&a, &&b| {
                positions[a]
                    .distance_squared(centroid)
                    .total_cmp(&positions[b].distance_squared(centroid))
                    .then(a.cmp(&b))
            })
            .expect("leaves are non-empty");
        add(center, &mut covered, &mut chunks);
    }
    for i in 0..positions.len() {
        if !covered[i] {
            add(i, &mut covered, &mut chunks);
        }
    }
    chunks
}

/// The chunks of `positions` under `config`'s chunking.
pub fn make_chunks(positions: &[Vec3], config: &ScoreConfig) -> Vec<Chunk> {
    match config.chunking {
        Chunking::Overlapping => overlapping_chunks(
            positions,
            config.chunk_points,
            config.cell_m,
            config.core_fraction,
        ),
        Chunking::Tiled => tiled_chunks(positions, config.chunk_points, config.cell_m),
    }
}

fn voxel_hash<'a>(voxels: impl Iterator<Item = &'a IVec3>) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for v in voxels {
        v.to_array().hash(&mut h);
    }
    h.finish()
}

fn position_hash<'a>(points: impl Iterator<Item = &'a Vec3>) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for p in points {
        p.to_array().map(f32::to_bits).hash(&mut h);
    }
    h.finish()
}

/// Runs Δ-Net on chunks of P̃ and turns |Δ| into anomaly scores.
pub struct AnomalyScorer {
    pub model: DeltaNet,
    pub meta: ModelMeta,
    pub device: ModelDevice,
    pub config: ScoreConfig,
    /// Further Δ-Nets of `meta`'s architecture (beyond the paper: an
    /// ensemble, e.g. the same recipe trained with other seeds). A point's
    /// |Δ| in a chunk is the mean over `model` and these, before chunks are
    /// combined; empty (the default) is the paper's single network.
    ensemble: Vec<DeltaNet>,
    cache: HashMap<ChunkKey, CachedChunk>,
    last_max: f32,
}

impl AnomalyScorer {
    pub fn new(model: DeltaNet, meta: ModelMeta, device: ModelDevice, config: ScoreConfig) -> Self {
        Self {
            model,
            meta,
            device,
            config,
            ensemble: Vec::new(),
            cache: HashMap::default(),
            last_max: 0.0,
        }
    }

    /// The same scorer averaging |Δ| over `model` and `ensemble` (networks
    /// of the same architecture as `model`, [`ModelMeta::model`]).
    pub fn with_ensemble(mut self, ensemble: Vec<DeltaNet>) -> Self {
        self.ensemble = ensemble;
        self.cache.clear();
        self
    }

    /// Networks whose |Δ| a chunk's value averages: 1 + the ensemble's.
    pub fn networks(&self) -> usize {
        1 + self.ensemble.len()
    }

    /// Forgets cached chunks (e.g. between episodes).
    pub fn reset(&mut self) {
        self.cache.clear();
        self.last_max = 0.0;
    }

    /// Δ for each chunk of every batch (chunk-frame inputs), in order, with
    /// up to `config.parallel_calls` network calls at once. With an
    /// ensemble, each input yields one Δ list per network, consecutive
    /// (`model`'s first).
    fn deltas_of_batches(
        &self,
        batches: &[Vec<ChunkInput>],
        bar: &indicatif::ProgressBar,
    ) -> Vec<Vec<Vec<Vec3>>> {
        let workers = self.config.parallel_calls.clamp(1, batches.len().max(1));
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut out: Vec<Vec<Vec<Vec3>>> = vec![Vec::new(); batches.len()];
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    // A module clone shares the weight tensors; each thread needs its own handle.
                    let networks: Vec<DeltaNet> = std::iter::once(&self.model)
                        .chain(&self.ensemble)
                        .cloned()
                        .collect();
                    let device = self.device.device.clone();
                    let (next, meta) = (&next, &self.meta);
                    scope.spawn(move || {
                        let mut done = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(b) = batches.get(i) else { break };
                            let per_network: Vec<Vec<Vec<Vec3>>> = networks
                                .iter()
                                .map(|net| chunk_deltas(net, meta, &device, b))
                                .collect();
                            let mut lists: Vec<_> =
                                per_network.into_iter().map(Vec::into_iter).collect();
                            let mut interleaved = Vec::with_capacity(b.len() * networks.len());
                            for _ in 0..b.len() {
                                interleaved.extend(lists.iter_mut().filter_map(Iterator::next));
                            }
                            done.push((i, interleaved));
                            bar.inc(b.len() as u64);
                        }
                        done
                    })
                })
                .collect();
            for h in handles {
                let done = h
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                for (i, d) in done {
                    out[i] = d;
                }
            }
        });
        out
    }

    /// Anomaly scores of `points` (P̃ in voxel order, as the map returns it).
    pub fn score(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores> {
        let augmentations = self.config.augmentations;
        if !(1..=MAX_AUGMENTATIONS).contains(&augmentations) {
            return Err(crate::error::Error::invalid(
                "score.augmentations",
                format!("{augmentations}: expected 1..={MAX_AUGMENTATIONS}"),
            ));
        }
        let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
        let chunks = make_chunks(&positions, &self.config);
        let tiled = self.config.chunking == Chunking::Tiled;
        // The members a chunk scores: a tiled chunk only its core (its
        // context's outer points lack neighbours and would read as
        // anomalous: chunk seams), an overlapping chunk all of them.
        let scored = |ch: &Chunk| -> std::ops::Range<usize> {
            if tiled {
                0..ch.core
            } else {
                0..ch.members.len()
            }
        };
        let key = |ch: &Chunk| match ch.tile {
            Some(t) => ChunkKey::Tile(t),
            None => ChunkKey::Centre(points[ch.center].voxel),
        };
        let voxel = self.meta.data.voxel_m;
        let index: HashMap<IVec3, usize> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (p.voxel, i))
            .collect();
        let mut combined = Combiner::new(self.config.combine, points.len());
        let mut fresh: HashMap<ChunkKey, CachedChunk> = HashMap::default();
        let mut to_run: Vec<(&Chunk, [u64; 3])> = Vec::new();
        let mut reused = 0;
        let mut new_key = 0;
        for ch in &chunks {
            let signature = position_hash(ch.members.iter().map(|&m| &positions[m]));
            let voxel_signature = voxel_hash(ch.members.iter().map(|&m| &points[m].voxel));
            let core_voxel_signature =
                voxel_hash(ch.core_members().iter().map(|&m| &points[m].voxel));
            // Members (a prefix of them) within the tolerance of the
            // positions the cached result was computed from.
            let tol2 = self.config.reuse_tolerance_m.unwrap_or(0.0).powi(2);
            // Overlapping chunks keep the exact-core rule they were measured
            // with (docs/performance.md); tiled cores allow the drift.
            let core_tol2 = if tiled { tol2 } else { 0.0 };
            let near_cached = |c: &CachedChunk, members: &[usize], tol2: f32| {
                c.positions.len() >= members.len()
                    && members
                        .iter()
                        .zip(&c.positions)
                        .all(|(&m, q)| positions[m].distance_squared(*q) <= tol2)
            };
            let k = key(ch);
            let reuse = self.cache.get(&k).filter(|c| {
                c.signature == signature
                    || (c.voxel_signature == voxel_signature
                        && c.positions.len() == ch.members.len()
                        && near_cached(c, &ch.members, tol2))
                    || (c.core_voxel_signature == core_voxel_signature
                        && c.core_len == ch.core
                        && near_cached(c, ch.core_members(), core_tol2)
                        && c.max_raw < self.config.reuse_below * self.last_max)
            });
            match reuse {
                Some(c) => {
                    for (v, r, depth) in &c.values {
                        if let Some(&m) = index.get(v) {
                            combined.add(m, *r, *depth);
                        }
                    }
                    fresh.insert(k, c.clone());
                    reused += 1;
                }
                None => {
                    new_key += usize::from(!self.cache.contains_key(&k));
                    to_run.push((ch, [signature, voxel_signature, core_voxel_signature]))
                }
            }
        }
        let bar = crate::progress::progress(to_run.len() as u64, "Δ-Net chunks");
        let batches: Vec<&[(&Chunk, [u64; 3])]> = to_run.chunks(self.config.batch.max(1)).collect();
        let view_dirs = self.meta.model.view_dir_input;
        // Each chunk's augmented copies are consecutive in its batch.
        let inputs: Vec<Vec<ChunkInput>> = batches
            .iter()
            .map(|batch| {
                batch
                    .iter()
                    .flat_map(|(ch, _)| {
                        (0..augmentations).map(move |a| {
                            let (turns, mirror) = augmentation_frame(a);
                            chunk_input(points, ch, voxel, view_dirs, turns, mirror)
                        })
                    })
                    .collect()
            })
            .collect();
        let deltas = self.deltas_of_batches(&inputs, &bar);
        for (batch, batch_deltas) in batches.iter().zip(deltas) {
            for ((ch, [signature, voxel_signature, core_voxel_signature]), d) in batch
                .iter()
                .zip(batch_deltas.chunks(augmentations * self.networks()))
            {
                let magnitude = mean_magnitudes(d);
                let range = scored(ch);
                let len = ch.members.len();
                let values: Vec<(IVec3, f32, f32)> = range
                    .clone()
                    .map(|i| {
                        let depth = member_depth(i, len);
                        (points[ch.members[i]].voxel, magnitude[i], depth)
                    })
                    .collect();
                for (&m, &(_, r, depth)) in ch.members[range].iter().zip(&values) {
                    combined.add(m, r, depth);
                }
                let max_raw = values.iter().map(|v| v.1).fold(0.0, f32::max);
                fresh.insert(
                    key(ch),
                    CachedChunk {
                        signature: *signature,
                        voxel_signature: *voxel_signature,
                        core_voxel_signature: *core_voxel_signature,
                        core_len: ch.core,
                        positions: ch.members.iter().map(|&m| positions[m]).collect(),
                        values,
                        max_raw,
                    },
                );
            }
        }
        bar.finish_and_clear();
        let raw = combined.finish();
        let smoothed = self
            .config
            .smooth_radius_m
            .map(|r| smooth_over_neighbours(&positions, &raw, r));
        let to_normalise = smoothed.as_deref().unwrap_or(&raw);
        let score = normalise(
            to_normalise,
            self.config.normalisation,
            self.meta.complete_q99_m,
        )?;
        // The reuse rule compares chunks' raw |Δ| with the last call's largest.
        let raw_max = raw.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        self.last_max = if raw_max.is_finite() { raw_max } else { 0.0 };
        self.cache = fresh;
        Ok(AnomalyScores {
            raw,
            score,
            chunks: chunks.len(),
            chunks_run: to_run.len(),
            chunks_reused: reused,
            chunks_new_key: new_key,
        })
    }
}

/// Per point, the mean |Δ| over a chunk's augmented copies and networks
/// (one Δ list each).
fn mean_magnitudes(copies: &[Vec<Vec3>]) -> Vec<f32> {
    let n = copies.first().map_or(0, Vec::len);
    (0..n)
        .map(|i| copies.iter().map(|d| d[i].length()).sum::<f32>() / copies.len() as f32)
        .collect()
}

/// The network input of chunk `ch` of P̃ `points` in its frame turned and
/// mirrored as given (scoring without augmentation: 0, `false`): positions
/// and, when `view_dirs`, each point's [`SurfacePoint::view_dir`].
pub fn chunk_input(
    points: &[SurfacePoint],
    ch: &Chunk,
    voxel_m: f32,
    view_dirs: bool,
    quarter_turns: u32,
    mirror: bool,
) -> ChunkInput {
    let frame = ChunkFrame::new(points[ch.center].position, voxel_m, quarter_turns, mirror);
    let world: Vec<Vec3> = ch.members.iter().map(|&m| points[m].position).collect();
    ChunkInput {
        positions: frame.points(&world),
        view_dirs: if view_dirs {
            ch.members
                .iter()
                .map(|&m| frame.direction(points[m].view_dir()))
                .collect()
        } else {
            Vec::new()
        },
    }
}

/// Δ for each chunk (chunk-frame input) in one batched call of `model`.
fn chunk_deltas(
    model: &DeltaNet,
    meta: &ModelMeta,
    device: &burn::prelude::Device,
    inputs: &[ChunkInput],
) -> Vec<Vec<Vec3>> {
    let cfg = &meta.model;
    let grids: Vec<_> = inputs
        .iter()
        .map(|c| grid_coords(&c.positions, cfg.grid_size_m))
        .collect();
    let geo = build_geometry(&grids, cfg.levels(), cfg.patch_size, &Order::ALL);
    let tensors = GeometryTensors::new(&geo, device);
    let x = input_tensor(cfg, inputs.iter().map(ChunkInput::as_slices), device);
    let d: Vec<f32> = model
        .forward(x, &tensors)
        .to_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32");
    let mut out = Vec::with_capacity(inputs.len());
    let mut k = 0;
    for c in inputs {
        let len = c.positions.len();
        out.push(
            (0..len)
                .map(|i| Vec3::new(d[3 * (k + i)], d[3 * (k + i) + 1], d[3 * (k + i) + 2]))
                .collect(),
        );
        k += len;
    }
    out
}

/// Anomaly scores of P̃: what SCAGE asks of the prior. [`AnomalyScorer`]
/// (Δ-Net on overlapping chunks) is the implementation; the trait lets a
/// policy be tested with scores set by hand, and other scores be compared.
pub trait PointScorer {
    /// Scores of `points`, one per point, in their order.
    fn score_points(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores>;

    /// What scores: for Δ-Net, the weights' recipe, steps, final loss and
    /// calibration, so that an episode's record says which model made it
    /// (`null` for other scorers).
    fn describe(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

impl PointScorer for AnomalyScorer {
    fn score_points(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores> {
        self.score(points)
    }

    fn describe(&self) -> serde_json::Value {
        describe_weights(&self.meta, self.networks())
    }
}

/// Which model scores: the weights' recipe, steps, final loss, calibration
/// and channels, and how many networks are averaged (`--ensemble-weights`).
/// An episode records it, and a resumed bench compares it.
pub fn describe_weights(meta: &ModelMeta, networks: usize) -> serde_json::Value {
    serde_json::json!({
        "recipe": meta.recipe,
        "steps": meta.steps,
        "final_loss": meta.final_loss,
        "complete_q99_m": meta.complete_q99_m,
        "channels": meta.model.channels,
        "networks": networks,
    })
}
