//! P̃ → anomaly scores: cut the point store into overlapping chunks, run
//! Δ-Net on them in batches, take each point's largest |Δ| over the chunks it
//! belongs to, and min-max normalise over P̃ to s ∈ [0, 1].
//!
//! **Chunks** (deterministic): points in voxel order; each point not yet in
//! some chunk's core starts a chunk of its `chunk_points` nearest neighbours;
//! the nearest `core_fraction` of them form the core. Every point is in at
//! least one core, and chunks overlap by their outer parts.
//!
//! **Reuse rule**: a chunk is identified by its centre voxel; its signature
//! hashes its member voxels and their observation counts. If a chunk with the
//! same centre and signature was scored before and its largest |Δ| was below
//! `reuse_below` × the largest |Δ| of that run, its previous |Δ| values are
//! reused instead of running the network (unchanged, low-anomaly neighbourhoods).

use std::collections::HashMap;
use std::hash::{Hash, Hasher};

use burn::prelude::*;
use glam::{IVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::backend::ModelDevice;
use super::data::to_chunk_frame;
use super::delta_net::{DeltaNet, GeometryTensors};
use super::geometry::{build_geometry, grid_coords};
use super::serialize::Order;
use super::weights::ModelMeta;
use crate::error::Result;
use crate::map::SurfacePoint;

/// Inference settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScoreConfig {
    pub chunk_points: usize,
    pub core_fraction: f32,
    /// Chunks per network call.
    pub batch: usize,
    /// Reuse a chunk's previous result when unchanged and below this fraction of the max.
    pub reuse_below: f32,
}

impl Default for ScoreConfig {
    fn default() -> Self {
        Self {
            chunk_points: 4096,
            core_fraction: 0.5,
            batch: 4,
            reuse_below: 0.3,
        }
    }
}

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
}

#[derive(Clone, Debug)]
struct CachedChunk {
    signature: u64,
    raw: Vec<f32>,
    max_raw: f32,
}

/// A chunk of the point store: its centre point and member indices (nearest first).
#[derive(Clone, Debug)]
pub struct Chunk {
    pub center: usize,
    pub members: Vec<usize>,
}

/// Splits `positions` (in voxel order) into overlapping chunks.
pub fn make_chunks(positions: &[Vec3], chunk_points: usize, core_fraction: f32) -> Vec<Chunk> {
    if positions.is_empty() {
        return Vec::new();
    }
    let arr: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    let n = std::num::NonZero::new(chunk_points.min(positions.len()).max(1)).expect("n >= 1");
    let core = ((n.get() as f32 * core_fraction).ceil() as usize).clamp(1, n.get());
    let mut covered = vec![false; positions.len()];
    let mut chunks = Vec::new();
    for i in 0..positions.len() {
        if covered[i] {
            continue;
        }
        let members: Vec<usize> = tree
            .query(&arr[i])
            .nearest_n::<SquaredEuclidean<f32>>(n)
            .execute()
            .into_iter()
            .map(|r| r.item as usize)
            .collect();
        for &m in &members[..core.min(members.len())] {
            covered[m] = true;
        }
        covered[i] = true;
        chunks.push(Chunk { center: i, members });
    }
    chunks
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
            cache: HashMap::new(),
            last_max: 0.0,
        }
    }

    /// Forgets cached chunks (e.g. between episodes).
    pub fn reset(&mut self) {
        self.cache.clear();
        self.last_max = 0.0;
    }

    /// Δ for each chunk (chunk-frame input) in one batched call.
    pub fn deltas(&self, inputs: &[Vec<Vec3>]) -> Vec<Vec<Vec3>> {
        let cfg = &self.meta.model;
        let device = &self.device.device;
        let grids: Vec<_> = inputs
            .iter()
            .map(|p| grid_coords(p, cfg.grid_size_m))
            .collect();
        let geo = build_geometry(&grids, cfg.levels(), cfg.patch_size, &Order::ALL);
        let gt = GeometryTensors::new(&geo, device);
        let flat: Vec<f32> = inputs
            .iter()
            .flat_map(|c| c.iter().flat_map(|p| p.to_array()))
            .collect();
        let n = flat.len() / 3;
        let x = Tensor::<2>::from_data(TensorData::new(flat, [n, 3]), device);
        let d: Vec<f32> = self
            .model
            .forward(x, &gt)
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

    /// Anomaly scores of `points` (P̃ in voxel order, as the map returns it).
    pub fn score(&mut self, points: &[SurfacePoint]) -> Result<AnomalyScores> {
        let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
        let chunks = make_chunks(
            &positions,
            self.config.chunk_points,
            self.config.core_fraction,
        );
        let voxel = self.meta.data.voxel_m;
        let mut raw = vec![0.0f32; points.len()];
        let mut fresh: HashMap<IVec3, CachedChunk> = HashMap::new();
        let mut to_run: Vec<(IVec3, &Chunk, u64)> = Vec::new();
        let mut reused = 0;
        for ch in &chunks {
            let key = points[ch.center].voxel;
            let mut h = std::collections::hash_map::DefaultHasher::new();
            for &m in &ch.members {
                points[m].voxel.hash(&mut h);
                points[m].count.hash(&mut h);
            }
            let signature = h.finish();
            match self.cache.get(&key) {
                Some(c)
                    if c.signature == signature
                        && c.max_raw < self.config.reuse_below * self.last_max =>
                {
                    for (&m, &r) in ch.members.iter().zip(&c.raw) {
                        raw[m] = raw[m].max(r);
                    }
                    fresh.insert(key, c.clone());
                    reused += 1;
                }
                _ => to_run.push((key, ch, signature)),
            }
        }
        let bar = crate::jobs::progress(to_run.len() as u64, "Δ-Net chunks");
        for batch in to_run.chunks(self.config.batch.max(1)) {
            let inputs: Vec<Vec<Vec3>> = batch
                .iter()
                .map(|(_, ch, _)| {
                    let world: Vec<Vec3> = ch.members.iter().map(|&m| positions[m]).collect();
                    to_chunk_frame(&world, positions[ch.center], voxel, 0, false)
                })
                .collect();
            for ((key, ch, signature), d) in batch.iter().zip(self.deltas(&inputs)) {
                let r: Vec<f32> = d.iter().map(|v| v.length()).collect();
                for (&m, &v) in ch.members.iter().zip(&r) {
                    raw[m] = raw[m].max(v);
                }
                let max_raw = r.iter().copied().fold(0.0, f32::max);
                fresh.insert(
                    *key,
                    CachedChunk {
                        signature: *signature,
                        raw: r,
                        max_raw,
                    },
                );
            }
            bar.inc(batch.len() as u64);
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
        })
    }
}
