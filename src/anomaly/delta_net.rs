//! Δ-Net: a denoising point-cloud autoencoder on the Point Transformer V3
//! design, in Burn. Read top-down: serialize (geometry.rs) → stem → encoder
//! stages (blocks, then stride-2 grid pooling) down to a 512-channel latent →
//! decoder stages (unpooling, then blocks) with **no skip connections** →
//! MLP head → Δ. `pred = noisy + Δ`.
//!
//! Each block is pre-norm: `x += xCPE(x)`, `x += Attn(LN(x))` over fixed-size
//! patches of a serialization order (blocks cycle through the orders),
//! `x += MLP(LN(x))`. xCPE is a submanifold 3×3×3 sparse convolution: gather
//! the 27 neighbour rows, one matmul. The decoder sees only the latent and
//! the batch geometry (integer index tensors), never encoder features.

use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::IndexingUpdateOp;
use burn::tensor::activation::{gelu, softmax};

use glam::Vec3;

use super::geometry::BatchGeometry;
use super::serialize::Order;

/// Serialises model initialisation (see [`DeltaNetConfig::init_seeded`]).
static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Shape and size of a Δ-Net. Lengths: `channels`, `enc_depths`, `heads` one
/// per level; `dec_depths` one per decoder stage (levels 0..L-2).
#[derive(Config, Debug, PartialEq)]
pub struct DeltaNetConfig {
    pub channels: Vec<usize>,
    pub enc_depths: Vec<usize>,
    pub dec_depths: Vec<usize>,
    pub heads: Vec<usize>,
    /// Points per attention patch.
    #[config(default = 64)]
    pub patch_size: usize,
    /// Hidden width of a block's MLP, as a multiple of its channels.
    #[config(default = 2)]
    pub mlp_ratio: usize,
    /// Level-0 grid cell, metres (about one point per cell).
    #[config(default = 0.05)]
    pub grid_size_m: f32,
    /// Beyond the paper (issue 13): besides its position, each point's
    /// input carries the unit direction from it towards where the sensor
    /// saw it from (`SurfacePoint::view_dir`, in the chunk frame), so the
    /// network can tell on which side of a surface the sensor was and so
    /// where its occlusion shadows lie. Sidecars written before this field
    /// existed read as `false` (positions only, the paper's input;
    /// `weights::parse_meta`).
    #[config(default = false)]
    pub view_dir_input: bool,
}

/// Named sizes.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
pub enum Preset {
    /// ~1.6 M parameters; trains on 2 CPU cores in about an hour (the
    /// paper-recipe model shipped as `assets/delta_net_tiny.bpk`).
    Tiny,
    /// `tiny` at half the width below the latent (16-32-64, then 512), ~0.45 M
    /// parameters: 1.9× tiny's inference rate and 2.3× its training rate on
    /// 2 CPU cores (`scage profile delta-net --presets tiny,fast --backends
    /// flex`, docs/performance.md), for the faster episodes of issue 12;
    /// the embedded default's preset.
    Fast,
    /// ~10 M parameters.
    Small,
    /// The paper-scale model: channels 32-64-128-256-512, encoder depths
    /// 2-2-2-6-2 and the mirrored decoder 6-2-2-2 (~49 M parameters).
    Base,
}

impl DeltaNetConfig {
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Tiny => DeltaNetConfig::new(
                vec![32, 64, 128, 512],
                vec![1, 1, 1, 0],
                vec![1, 1, 1],
                vec![2, 4, 8, 16],
            )
            .with_patch_size(64),
            Preset::Fast => DeltaNetConfig::new(
                vec![16, 32, 64, 512],
                vec![1, 1, 1, 0],
                vec![1, 1, 1],
                vec![1, 2, 4, 8],
            )
            .with_patch_size(64),
            Preset::Small => DeltaNetConfig::new(
                vec![32, 64, 128, 256, 512],
                vec![1, 1, 2, 2, 1],
                vec![1, 1, 1, 1],
                vec![2, 4, 8, 16, 32],
            )
            .with_patch_size(128),
            Preset::Base => DeltaNetConfig::new(
                vec![32, 64, 128, 256, 512],
                vec![2, 2, 2, 6, 2],
                vec![2, 2, 2, 6],
                vec![2, 4, 8, 16, 32],
            )
            .with_patch_size(128),
        }
    }

    pub fn levels(&self) -> usize {
        self.channels.len()
    }

    /// Input features per point: the chunk-frame position (3), then the
    /// unit view direction (3) when [`Self::view_dir_input`] is set.
    pub fn in_features(&self) -> usize {
        if self.view_dir_input { 6 } else { 3 }
    }

    /// Checks the lists agree and sizes are positive, naming the field.
    pub fn validate(&self) -> crate::Result<()> {
        let l = self.channels.len();
        let bad = |f: &str, m: String| Err(crate::Error::invalid(format!("delta_net.{f}"), m));
        if l < 2 {
            return bad("channels", "need at least 2 levels".into());
        }
        if self.enc_depths.len() != l || self.heads.len() != l {
            return bad(
                "enc_depths/heads",
                format!("need one entry per level ({l})"),
            );
        }
        if self.dec_depths.len() != l - 1 {
            return bad(
                "dec_depths",
                format!("need one entry per decoder stage ({})", l - 1),
            );
        }
        for (c, h) in self.channels.iter().zip(&self.heads) {
            if *c == 0 || *h == 0 || c % h != 0 {
                return bad("heads", format!("{h} heads do not divide {c} channels"));
            }
        }
        if *self.channels.last().unwrap() != 512 {
            return bad(
                "channels",
                "the deepest level (the latent) must have 512 channels".into(),
            );
        }
        if self.patch_size == 0 || !(0.001..=1.0).contains(&self.grid_size_m) {
            return bad(
                "patch_size/grid_size_m",
                "must be positive (grid 0.001..=1 m)".into(),
            );
        }
        Ok(())
    }

    /// A freshly initialised model, drawing from Burn's process-wide RNG.
    pub fn init(&self, device: &Device) -> DeltaNet {
        let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        self.build(device)
    }

    /// The model initialised from `seed`: the same weights for the same seed
    /// on one backend, even while other threads initialise models (Burn's RNG
    /// is process-wide, so seeding and drawing happen under one lock).
    pub fn init_seeded(&self, seed: u64, device: &Device) -> DeltaNet {
        let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        device.seed(seed);
        self.build(device)
    }

    fn build(&self, device: &Device) -> DeltaNet {
        let c = &self.channels;
        let l = c.len();
        let stage = |level: usize, depth: usize| Stage {
            blocks: (0..depth)
                .map(|_| Block::new(c[level], self.heads[level], self.mlp_ratio, device))
                .collect(),
        };
        let enc = (0..l).map(|i| stage(i, self.enc_depths[i])).collect();
        let dec = (0..l - 1).map(|i| stage(i, self.dec_depths[i])).collect();
        DeltaNet {
            stem: LinearConfig::new(self.in_features(), c[0]).init(device),
            stem_norm: LayerNormConfig::new(c[0]).init(device),
            enc,
            down: (0..l - 1)
                .map(|i| Resample {
                    proj: LinearConfig::new(c[i], c[i + 1]).init(device),
                    norm: LayerNormConfig::new(c[i + 1]).init(device),
                })
                .collect(),
            up: (0..l - 1)
                .map(|i| Resample {
                    proj: LinearConfig::new(c[i + 1], c[i]).init(device),
                    norm: LayerNormConfig::new(c[i]).init(device),
                })
                .collect(),
            dec,
            head_hidden: LinearConfig::new(c[0], c[0]).init(device),
            head_out: LinearConfig::new(c[0], 3)
                .with_initializer(burn::nn::Initializer::Zeros)
                .init(device),
        }
    }
}

/// One chunk's input in the chunk frame
/// ([`super::geometry::ChunkFrame`]): positions, metres, and per point the
/// unit direction towards the sensor that saw it (empty when the source has
/// no sensor, e.g. corrupted complete surface; read as zero vectors, "seen
/// from nowhere in particular").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChunkInput {
    pub positions: Vec<Vec3>,
    pub view_dirs: Vec<Vec3>,
}

/// The network input `[N, cfg.in_features()]` of a batch of chunks, rows in
/// chunk order: position, then (for a model with view-direction input) the
/// view direction. Each chunk is (positions, view directions); its view
/// directions must be empty (read as zero) or one per position.
pub fn input_tensor<'a>(
    cfg: &DeltaNetConfig,
    chunks: impl IntoIterator<Item = (&'a [Vec3], &'a [Vec3])>,
    device: &Device,
) -> Tensor<2> {
    let width = cfg.in_features();
    let mut flat = Vec::new();
    for (positions, view_dirs) in chunks {
        assert!(
            view_dirs.is_empty() || view_dirs.len() == positions.len(),
            "a chunk has {} view directions for {} points",
            view_dirs.len(),
            positions.len()
        );
        for (i, p) in positions.iter().enumerate() {
            flat.extend(p.to_array());
            if cfg.view_dir_input {
                flat.extend(view_dirs.get(i).copied().unwrap_or(Vec3::ZERO).to_array());
            }
        }
    }
    let n = flat.len() / width;
    Tensor::<2>::from_data(TensorData::new(flat, [n, width]), device)
}

impl ChunkInput {
    /// As [`input_tensor`] takes it.
    pub fn as_slices(&self) -> (&[Vec3], &[Vec3]) {
        (&self.positions, &self.view_dirs)
    }
}

/// The batch geometry as index tensors on the model's device.
pub struct GeometryTensors {
    pub levels: Vec<LevelTensors>,
    pub pools: Vec<PoolTensors>,
    pub patch_size: usize,
}

pub struct LevelTensors {
    pub len: usize,
    /// The same neighbourhood as a rulebook: for each of the 27 offsets, the
    /// (output row, input row) pairs whose neighbour cell is occupied
    /// (`None` when no point has a neighbour at that offset).
    pub rulebook: Vec<Option<(Tensor<1, Int>, Tensor<1, Int>)>>,
    /// Per order: padded patch sequence, inverse positions, patch count.
    pub orders: Vec<(Tensor<1, Int>, Tensor<1, Int>, usize)>,
}

pub struct PoolTensors {
    pub children: Tensor<1, Int>,
    pub width: usize,
    pub parent: Tensor<1, Int>,
}

fn index_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i32> = v.iter().map(|&i| i as i32).collect();
    Tensor::<1, Int>::from_data(TensorData::new(data, [v.len()]), device)
}

impl GeometryTensors {
    pub fn new(g: &BatchGeometry, device: &Device) -> Self {
        Self {
            levels: g
                .levels
                .iter()
                .map(|l| LevelTensors {
                    len: l.len,
                    rulebook: rulebook(&l.neighbors, l.len)
                        .iter()
                        .map(|(out, inp)| {
                            (!out.is_empty())
                                .then(|| (index_tensor(out, device), index_tensor(inp, device)))
                        })
                        .collect(),
                    orders: l
                        .orders
                        .iter()
                        .map(|o| {
                            (
                                index_tensor(&o.padded, device),
                                index_tensor(&o.inverse, device),
                                o.patches,
                            )
                        })
                        .collect(),
                })
                .collect(),
            pools: g
                .pools
                .iter()
                .map(|p| PoolTensors {
                    children: index_tensor(&p.children, device),
                    width: p.width,
                    parent: index_tensor(&p.parent, device),
                })
                .collect(),
            patch_size: g.patch_size,
        }
    }
}

/// Per offset of the 3×3×3 neighbourhood, the (output row, input row) pairs
/// of `neighbors` (`[len × 27]`, `len` = empty cell) whose cell is occupied.
pub fn rulebook(neighbors: &[u32], len: usize) -> Vec<(Vec<u32>, Vec<u32>)> {
    let mut book = vec![(Vec::new(), Vec::new()); 27];
    for (i, row) in neighbors.chunks_exact(27).enumerate() {
        for (k, &j) in row.iter().enumerate() {
            if (j as usize) < len {
                book[k].0.push(i as u32);
                book[k].1.push(j);
            }
        }
    }
    book
}

/// The sparse 3×3×3 convolution positional encoding (xCPE), then a norm.
/// Computed from the rulebook: per offset, the occupied neighbours' rows
/// times that offset's `[C, C]` block of the weight, added into their output
/// rows. On a surface about a third of the 27 neighbour cells are occupied,
/// so this does a third of the multiply-adds of gathering all 27 rows
/// (zeros for empty cells) into one `[M, 27C]` matmul, which
/// [`SparseConv::forward_dense`] keeps as the reference (the two differ only
/// in the order of the sums; tested).
#[derive(Module, Debug)]
pub struct SparseConv {
    pub weight: Linear,
    pub norm: LayerNorm,
}

impl SparseConv {
    pub fn new(c: usize, device: &Device) -> Self {
        Self {
            weight: LinearConfig::new(27 * c, c).init(device),
            norm: LayerNormConfig::new(c).init(device),
        }
    }

    /// `x: [M, C]` → `[M, C]`.
    pub fn forward(&self, x: Tensor<2>, level: &LevelTensors) -> Tensor<2> {
        let [m, c] = x.dims();
        let w = self.weight.weight.val(); // [27C, C]: offset k's rows k·C..(k+1)·C
        let mut acc = Tensor::<2>::zeros([m, c], &x.device());
        for (k, pairs) in level.rulebook.iter().enumerate() {
            if let Some((out, inp)) = pairs {
                let wk = w.clone().narrow(0, k * c, c); // [C, C]
                let y = x.clone().select(0, inp.clone()).matmul(wk); // [n_k, C]
                acc = acc.select_assign(0, out.clone(), y, IndexingUpdateOp::Add);
            }
        }
        if let Some(b) = &self.weight.bias {
            acc = acc + b.val().unsqueeze_dim(0);
        }
        self.norm.forward(acc)
    }

    /// The reference formulation: gather all 27 neighbour rows (a zero row
    /// for an empty cell) into `[M, 27C]` and apply the weight in one matmul;
    /// `neighbors` is the level's `[M × 27]` table
    /// ([`super::geometry::LevelGeometry::neighbors`], `M` = empty cell).
    pub fn forward_dense(&self, x: Tensor<2>, neighbors: &[u32]) -> Tensor<2> {
        let [m, c] = x.dims();
        let device = x.device();
        // Row M is the zero feature of an empty neighbour cell.
        let padded = Tensor::cat(vec![x, Tensor::zeros([1, c], &device)], 0); // [M+1, C]
        let gathered = padded
            .select(0, index_tensor(neighbors, &device))
            .reshape([m, 27 * c]); // [M, 27C]
        self.norm.forward(self.weight.forward(gathered))
    }
}

/// Multi-head self-attention within patches of one serialization order.
#[derive(Module, Debug)]
pub struct PatchAttention {
    pub qkv: Linear,
    pub proj: Linear,
    #[module(skip)]
    pub heads: usize,
}

impl PatchAttention {
    /// `x: [M, C]` → `[M, C]`, attending within the patches of `order`.
    pub fn forward(
        &self,
        x: Tensor<2>,
        order: &(Tensor<1, Int>, Tensor<1, Int>, usize),
        k: usize,
    ) -> Tensor<2> {
        let [_, c] = x.dims();
        let (padded, inverse, patches) = order;
        let (h, d) = (self.heads, c / self.heads);
        let seq = x.select(0, padded.clone()); // [P·K, C]
        let qkv = self.qkv.forward(seq).reshape([*patches, k, 3, h, d]); // [P, K, 3, H, d]
        let part = |i: usize| {
            qkv.clone()
                .narrow(2, i, 1)
                .reshape([*patches, k, h, d])
                .swap_dims(1, 2) // [P, H, K, d]
        };
        let (q, kk, v) = (part(0), part(1), part(2));
        let scores = q.matmul(kk.swap_dims(2, 3)).div_scalar((d as f32).sqrt()); // [P, H, K, K]
        let out = softmax(scores, 3).matmul(v); // [P, H, K, d]
        let out = out.swap_dims(1, 2).reshape([*patches * k, c]); // [P·K, C]
        self.proj.forward(out).select(0, inverse.clone()) // [M, C]
    }
}

/// One pre-norm transformer block.
#[derive(Module, Debug)]
pub struct Block {
    pub cpe: SparseConv,
    pub norm1: LayerNorm,
    pub attn: PatchAttention,
    pub norm2: LayerNorm,
    pub fc1: Linear,
    pub fc2: Linear,
}

impl Block {
    pub fn new(c: usize, heads: usize, mlp_ratio: usize, device: &Device) -> Self {
        Self {
            cpe: SparseConv::new(c, device),
            norm1: LayerNormConfig::new(c).init(device),
            attn: PatchAttention {
                qkv: LinearConfig::new(c, 3 * c).init(device),
                proj: LinearConfig::new(c, c).init(device),
                heads,
            },
            norm2: LayerNormConfig::new(c).init(device),
            fc1: LinearConfig::new(c, mlp_ratio * c).init(device),
            fc2: LinearConfig::new(mlp_ratio * c, c).init(device),
        }
    }

    /// `x: [M, C]` → `[M, C]`, attention along serialization order `order`.
    pub fn forward(&self, x: Tensor<2>, level: &LevelTensors, order: usize, k: usize) -> Tensor<2> {
        let x = x.clone() + self.cpe.forward(x, level);
        let x = x.clone()
            + self.attn.forward(
                self.norm1.forward(x),
                &level.orders[order % level.orders.len()],
                k,
            );
        x.clone()
            + self
                .fc2
                .forward(gelu(self.fc1.forward(self.norm2.forward(x))))
    }
}

/// A stage: blocks at one level, cycling through the level's orders.
#[derive(Module, Debug)]
pub struct Stage {
    pub blocks: Vec<Block>,
}

impl Stage {
    pub fn forward(&self, mut x: Tensor<2>, level: &LevelTensors, k: usize) -> Tensor<2> {
        for (i, b) in self.blocks.iter().enumerate() {
            x = b.forward(x, level, i, k);
        }
        x
    }
}

/// Linear projection + LayerNorm + GELU around a pooling or unpooling step.
#[derive(Module, Debug)]
pub struct Resample {
    pub proj: Linear,
    pub norm: LayerNorm,
}

impl Resample {
    /// Pooling: `x: [M_l, C_l]` → `[M_{l+1}, C_{l+1}]`, max over each parent's children.
    pub fn pool(&self, x: Tensor<2>, pool: &PoolTensors, parents: usize) -> Tensor<2> {
        let y = self.proj.forward(x); // [M_l, C']
        let [_, c] = y.dims();
        let rows = y
            .select(0, pool.children.clone())
            .reshape([parents, pool.width, c]); // [M', W, C']
        gelu(self.norm.forward(rows.max_dim(1).reshape([parents, c])))
    }

    /// Unpooling: `x: [M_{l+1}, C_{l+1}]` → `[M_l, C_l]`, each child takes its parent's row.
    pub fn unpool(&self, x: Tensor<2>, pool: &PoolTensors) -> Tensor<2> {
        gelu(
            self.norm
                .forward(self.proj.forward(x.select(0, pool.parent.clone()))),
        )
    }
}

/// The Δ-Net.
#[derive(Module, Debug)]
pub struct DeltaNet {
    pub stem: Linear,
    pub stem_norm: LayerNorm,
    pub enc: Vec<Stage>,
    pub down: Vec<Resample>,
    pub up: Vec<Resample>,
    pub dec: Vec<Stage>,
    pub head_hidden: Linear,
    pub head_out: Linear,
}

impl DeltaNet {
    /// `points: [N, in_features]` chunk-local inputs ([`input_tensor`]) →
    /// `Δ: [N, 3]`, metres.
    pub fn forward(&self, points: Tensor<2>, geo: &GeometryTensors) -> Tensor<2> {
        let latent = self.encode(points, geo, None);
        self.decode(latent, geo)
    }

    /// Encoder: `[N, in_features]` → latent `[M_{L-1}, 512]`. With `taps`, also returns
    /// each level's output (before pooling) for inspection.
    pub fn encode(
        &self,
        points: Tensor<2>,
        geo: &GeometryTensors,
        taps: Option<&mut Vec<Tensor<2>>>,
    ) -> Tensor<2> {
        let x = gelu(self.stem_norm.forward(self.stem.forward(points))); // [N, C0]
        self.encode_from(0, x, geo, taps)
    }

    /// Runs the encoder from level `level`'s blocks on, given that level's input.
    pub fn encode_from(
        &self,
        level: usize,
        mut x: Tensor<2>,
        geo: &GeometryTensors,
        mut taps: Option<&mut Vec<Tensor<2>>>,
    ) -> Tensor<2> {
        let k = geo.patch_size;
        for l in level..self.enc.len() {
            x = self.enc[l].forward(x, &geo.levels[l], k); // [M_l, C_l]
            if let Some(t) = taps.as_deref_mut() {
                t.push(x.clone());
            }
            if l + 1 < self.enc.len() {
                x = self.down[l].pool(x, &geo.pools[l], geo.levels[l + 1].len); // [M_{l+1}, C_{l+1}]
            }
        }
        x
    }

    /// Decoder: latent `[M_{L-1}, 512]` + geometry → `Δ: [N, 3]`. It receives
    /// no encoder features: only the latent and the index tensors.
    pub fn decode(&self, latent: Tensor<2>, geo: &GeometryTensors) -> Tensor<2> {
        let k = geo.patch_size;
        let mut x = latent;
        for l in (0..self.dec.len()).rev() {
            x = self.up[l].unpool(x, &geo.pools[l]); // [M_l, C_l]
            x = self.dec[l].forward(x, &geo.levels[l], k);
        }
        self.head_out.forward(gelu(self.head_hidden.forward(x))) // [N, 3]
    }
}

/// The orders blocks cycle through, shuffled per training step (seeded).
pub fn shuffled_orders(seed: u64) -> Vec<Order> {
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    let mut o = Order::ALL.to_vec();
    o.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    o
}
