//! P̃ → anomaly scores: cut the point store into overlapping chunks, run
//! Δ-Net on them in batches, take each point's largest |Δ| over the chunks it
//! belongs to, and min-max normalise over P̃ to s ∈ [0, 1].
//!
//! **Chunks** (deterministic, shaped like the training chunks: the
//! `chunk_points` nearest neighbours of a centre point). Centres come from a
//! fixed world grid of `cell_m` cubes, split octree-wise until a leaf holds at
//! most half a chunk; each leaf not yet covered by an earlier chunk gets a
//! chunk around its point nearest its centroid; members lie within
//! 2 × `cell_m` of the centre. Points still uncovered (rare:
//! elongated leaves) start chunks of their own. Because the grid is fixed,
//! an unchanged region keeps its chunks as the map grows elsewhere, which is
//! what makes the reuse rule below effective.
//!
//! **Reuse rule** (the paper's "skip re-processing low-anomaly
//! neighbourhoods"): a chunk is identified by its centre voxel. If its member
//! positions are identical to the last call, its |Δ| is reused (lossless: same
//! input, same output). If only its outer part changed (the nearest
//! `core_fraction` of members is unchanged) and its largest |Δ| was below
//! `reuse_below` × the previous call's largest |Δ|, the previous values are
//! reused for the members that still exist instead of running the network.
//! If its member voxels are the same and no member moved farther than
//! `reuse_tolerance_m` from the positions the cached result was computed on
//! (re-observation drift), the result is reused too.

use rustc_hash::FxHashMap as HashMap;
use std::hash::{Hash, Hasher};

use burn::prelude::*;
use glam::{IVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::backend::ModelDevice;
use super::delta_net::{DeltaNet, GeometryTensors};
use super::geometry::{build_geometry, grid_coords, to_chunk_frame};
use super::serialize::Order;
use super::weights::ModelMeta;
use crate::error::Result;
use crate::map::SurfacePoint;

/// Inference settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreConfig {
    pub chunk_points: usize,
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
    /// Reuse a chunk's previous result when unchanged and below this fraction of the max.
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
}

impl Default for ScoreConfig {
    fn default() -> Self {
        Self {
            chunk_points: 4096,
            core_fraction: 0.5,
            cell_m: 2.0,
            batch: 4,
            parallel_calls: 2,
            reuse_below: 0.3,
            reuse_tolerance_m: Some(REUSE_TOLERANCE_M),
        }
    }
}

/// Default [`ScoreConfig::reuse_tolerance_m`]: a tenth of a 5 cm voxel (set
/// by hand from the drift of re-observed voxels; its effect on episodes is
/// measured in docs/performance.md, not tuned on proc-10).
pub const REUSE_TOLERANCE_M: f32 = 0.005;

/// Scores of one call, aligned with the input points.
#[derive(Clone, Debug, Default)]
pub struct AnomalyScores {
    /// Largest |Δ| over the chunks containing the point, metres.
    pub raw: Vec<f32>,
    /// `raw` min-max normalised over the point set, in [0, 1].
    pub score: Vec<f32>,
    pub chunks: usize,
    pub chunks_run: usize,
    pub chunks_reused: usize,
    /// Chunks run because no chunk had that centre in the last call (the
    /// others that ran had a cached result whose members changed).
    pub chunks_new_centre: usize,
}

#[derive(Clone, Debug)]
struct CachedChunk {
    /// Hash of all member positions.
    signature: u64,
    /// Hash of the core members' positions.
    core_signature: u64,
    /// Hash of the member voxels (in member order).
    voxel_signature: u64,
    /// Member positions the values were computed from.
    positions: Vec<Vec3>,
    /// Member voxels and their |Δ|, metres.
    values: Vec<(IVec3, f32)>,
    max_raw: f32,
}

/// A chunk of the point store: its centre point and member indices (nearest first).
#[derive(Clone, Debug)]
pub struct Chunk {
    pub center: usize,
    pub members: Vec<usize>,
}

/// Grid leaves: points bucketed into `cell_m` cubes, split octree-wise
/// until at most `max_points` each; sorted by cell and octant path.
fn grid_leaves(positions: &[Vec3], cell_m: f32, max_points: usize) -> Vec<Vec<usize>> {
    let mut cells: std::collections::BTreeMap<[i32; 3], Vec<usize>> =
        std::collections::BTreeMap::new();
    for (i, p) in positions.iter().enumerate() {
        cells
            .entry((*p / cell_m).floor().as_ivec3().to_array())
            .or_default()
            .push(i);
    }
    let mut leaves = Vec::new();
    for (key, members) in cells {
        let lo = IVec3::from_array(key).as_vec3() * cell_m;
        split_leaf(
            positions,
            members,
            lo,
            cell_m,
            max_points.max(1),
            0,
            &mut leaves,
        );
    }
    leaves
}

fn split_leaf(
    positions: &[Vec3],
    members: Vec<usize>,
    lo: Vec3,
    size: f32,
    max_points: usize,
    depth: u32,
    out: &mut Vec<Vec<usize>>,
) {
    if members.len() <= max_points || depth >= 8 {
        out.push(members);
        return;
    }
    let half = size / 2.0;
    let mid = lo + Vec3::splat(half);
    let mut octants: [Vec<usize>; 8] = Default::default();
    for m in members {
        let p = positions[m];
        let o = (p.x >= mid.x) as usize
            | ((p.y >= mid.y) as usize) << 1
            | ((p.z >= mid.z) as usize) << 2;
        octants[o].push(m);
    }
    for (o, part) in octants.into_iter().enumerate() {
        if !part.is_empty() {
            let off =
                Vec3::new((o & 1) as f32, ((o >> 1) & 1) as f32, ((o >> 2) & 1) as f32) * half;
            split_leaf(positions, part, lo + off, half, max_points, depth + 1, out);
        }
    }
}

/// Splits `positions` (in voxel order) into overlapping chunks of the
/// `chunk_points` nearest neighbours of their centres (see the module docs);
/// every point is a member of at least one chunk.
pub fn make_chunks(positions: &[Vec3], chunk_points: usize, cell_m: f32) -> Vec<Chunk> {
    if positions.is_empty() {
        return Vec::new();
    }
    let arr: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    let n = chunk_points.min(positions.len()).max(1);
    // Ask for a few more than needed and break distance ties by position, so
    // a chunk's members do not depend on how the tree split far-away points.
    let query_n = std::num::NonZero::new((n + 64).min(positions.len())).expect("n >= 1");
    // Members stay within 2 cells of the centre, so a chunk never bridges
    // separate parts of the map (a small far region gets a small chunk).
    let max_d2 = (2.0 * cell_m).powi(2);
    let mut covered = vec![false; positions.len()];
    let mut chunks = Vec::new();
    let add = |center: usize, covered: &mut Vec<bool>, chunks: &mut Vec<Chunk>| {
        let mut near: Vec<(f32, usize)> = tree
            .query(&arr[center])
            .nearest_n::<SquaredEuclidean<f32>>(query_n)
            .execute()
            .into_iter()
            .map(|r| (r.distance, r.item as usize))
            .collect();
        near.sort_by(|a, b| {
            a.0.total_cmp(&b.0)
                .then_with(|| arr[a.1].map(f32::to_bits).cmp(&arr[b.1].map(f32::to_bits)))
        });
        let members: Vec<usize> = near
            .into_iter()
            .take(n)
            .take_while(|(d2, _)| *d2 <= max_d2)
            .map(|(_, i)| i)
            .collect();
        for &m in &members {
            covered[m] = true;
        }
        covered[center] = true;
        chunks.push(Chunk { center, members });
    };
    for leaf in grid_leaves(positions, cell_m, n / 2) {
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
    cache: HashMap<IVec3, CachedChunk>,
    last_max: f32,
}

impl AnomalyScorer {
    pub fn new(model: DeltaNet, meta: ModelMeta, device: ModelDevice, config: ScoreConfig) -> Self {
        Self {
            model,
            meta,
            device,
            config,
            cache: HashMap::default(),
            last_max: 0.0,
        }
    }

    /// Forgets cached chunks (e.g. between episodes).
    pub fn reset(&mut self) {
        self.cache.clear();
        self.last_max = 0.0;
    }

    /// Δ for each chunk of every batch (chunk-frame inputs), in order, with
    /// up to `config.parallel_calls` network calls at once.
    fn deltas_of_batches(
        &self,
        batches: &[Vec<Vec<Vec3>>],
        bar: &indicatif::ProgressBar,
    ) -> Vec<Vec<Vec<Vec3>>> {
        let workers = self.config.parallel_calls.clamp(1, batches.len().max(1));
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut out: Vec<Vec<Vec<Vec3>>> = vec![Vec::new(); batches.len()];
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    // A module clone shares the weight tensors; each thread needs its own handle.
                    let (model, device) = (self.model.clone(), self.device.device.clone());
                    let (next, meta) = (&next, &self.meta);
                    scope.spawn(move || {
                        let mut done = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(b) = batches.get(i) else { break };
                            done.push((i, chunk_deltas(&model, meta, &device, b)));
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
        let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
        let chunks = make_chunks(&positions, self.config.chunk_points, self.config.cell_m);
        let voxel = self.meta.data.voxel_m;
        let index: HashMap<IVec3, usize> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (p.voxel, i))
            .collect();
        let mut raw = vec![0.0f32; points.len()];
        let mut fresh: HashMap<IVec3, CachedChunk> = HashMap::default();
        let mut to_run: Vec<(IVec3, &Chunk, [u64; 3])> = Vec::new();
        let mut reused = 0;
        let mut new_centre = 0;
        for ch in &chunks {
            let key = points[ch.center].voxel;
            let core = ((ch.members.len() as f32 * self.config.core_fraction).ceil() as usize)
                .clamp(1, ch.members.len());
            let signature = position_hash(ch.members.iter().map(|&m| &positions[m]));
            let core_signature = position_hash(ch.members[..core].iter().map(|&m| &positions[m]));
            let voxel_signature = voxel_hash(ch.members.iter().map(|&m| &points[m].voxel));
            let within_tolerance = |c: &CachedChunk| {
                self.config.reuse_tolerance_m.is_some_and(|tol| {
                    c.voxel_signature == voxel_signature
                        && c.positions.len() == ch.members.len()
                        && ch
                            .members
                            .iter()
                            .zip(&c.positions)
                            .all(|(&m, q)| positions[m].distance_squared(*q) <= tol * tol)
                })
            };
            let reuse = self.cache.get(&key).filter(|c| {
                c.signature == signature
                    || within_tolerance(c)
                    || (c.core_signature == core_signature
                        && c.max_raw < self.config.reuse_below * self.last_max)
            });
            match reuse {
                Some(c) => {
                    for (v, r) in &c.values {
                        if let Some(&m) = index.get(v) {
                            raw[m] = raw[m].max(*r);
                        }
                    }
                    fresh.insert(key, c.clone());
                    reused += 1;
                }
                None => {
                    new_centre += usize::from(!self.cache.contains_key(&key));
                    to_run.push((key, ch, [signature, core_signature, voxel_signature]))
                }
            }
        }
        let bar = crate::progress::progress(to_run.len() as u64, "Δ-Net chunks");
        let batches: Vec<&[(IVec3, &Chunk, [u64; 3])]> =
            to_run.chunks(self.config.batch.max(1)).collect();
        let inputs: Vec<Vec<Vec<Vec3>>> = batches
            .iter()
            .map(|batch| {
                batch
                    .iter()
                    .map(|(_, ch, _)| {
                        let world: Vec<Vec3> = ch.members.iter().map(|&m| positions[m]).collect();
                        to_chunk_frame(&world, positions[ch.center], voxel, 0, false)
                    })
                    .collect()
            })
            .collect();
        let deltas = self.deltas_of_batches(&inputs, &bar);
        for (batch, batch_deltas) in batches.iter().zip(deltas) {
            for ((key, ch, [signature, core_signature, voxel_signature]), d) in
                batch.iter().zip(batch_deltas)
            {
                let r: Vec<f32> = d.iter().map(|v| v.length()).collect();
                for (&m, &v) in ch.members.iter().zip(&r) {
                    raw[m] = raw[m].max(v);
                }
                let max_raw = r.iter().copied().fold(0.0, f32::max);
                let values = ch
                    .members
                    .iter()
                    .zip(&r)
                    .map(|(&m, &v)| (points[m].voxel, v))
                    .collect();
                fresh.insert(
                    *key,
                    CachedChunk {
                        signature: *signature,
                        core_signature: *core_signature,
                        voxel_signature: *voxel_signature,
                        positions: ch.members.iter().map(|&m| positions[m]).collect(),
                        values,
                        max_raw,
                    },
                );
            }
        }
        bar.finish_and_clear();
        let (lo, hi) = raw
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let span = hi - lo;
        let score = raw
            .iter()
            .map(|v| if span > 0.0 { (v - lo) / span } else { 0.0 })
            .collect();
        self.last_max = if hi.is_finite() { hi } else { 0.0 };
        self.cache = fresh;
        Ok(AnomalyScores {
            raw,
            score,
            chunks: chunks.len(),
            chunks_run: to_run.len(),
            chunks_reused: reused,
            chunks_new_centre: new_centre,
        })
    }
}

/// Δ for each chunk (chunk-frame input) in one batched call of `model`.
fn chunk_deltas(
    model: &DeltaNet,
    meta: &ModelMeta,
    device: &burn::prelude::Device,
    inputs: &[Vec<Vec3>],
) -> Vec<Vec<Vec3>> {
    let cfg = &meta.model;
    let grids: Vec<_> = inputs
        .iter()
        .map(|p| grid_coords(p, cfg.grid_size_m))
        .collect();
    let geo = build_geometry(&grids, cfg.levels(), cfg.patch_size, &Order::ALL);
    let tensors = GeometryTensors::new(&geo, device);
    let flat: Vec<f32> = inputs
        .iter()
        .flat_map(|c| c.iter().flat_map(|p| p.to_array()))
        .collect();
    let n = flat.len() / 3;
    let x = Tensor::<2>::from_data(TensorData::new(flat, [n, 3]), device);
    let d: Vec<f32> = model
        .forward(x, &tensors)
        .to_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32");
    let mut out = Vec::with_capacity(inputs.len());
    let mut k = 0;
    for c in inputs {
        out.push(
            (0..c.len())
                .map(|i| Vec3::new(d[3 * (k + i)], d[3 * (k + i) + 1], d[3 * (k + i) + 2]))
                .collect(),
        );
        k += c.len();
    }
    out
}

/// Anomaly scores of P̃: what SCAGE asks of the prior. [`AnomalyScorer`]
/// (Δ-Net on overlapping chunks) is the implementation; the trait lets a
/// policy be tested with scores set by hand, and other scores be compared.
pub trait PointScorer {
    /// Scores of `points`, one per point, in their order.
    fn score_points(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores>;
}

impl PointScorer for AnomalyScorer {
    fn score_points(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores> {
        self.score(points)
    }
}
