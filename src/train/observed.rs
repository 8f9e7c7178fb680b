//! Training pairs from what exploration sees (issue 13). A training scene is
//! observed along short random trajectories with the real sensor and map
//! code (the CPU twins of depth rendering, back-projection and map
//! integration, optionally with the depth-noise model), and the input
//! chunks are cut from the resulting P̃ by the chunking scoring uses
//! ([`make_chunks`]), so their extents and densities are the ones Δ-Net
//! meets at inference. A chunk's target is the complete observable surface
//! of the same region: the scene's ground-truth surface, voxel-downsampled
//! like P̃ ([`SurfaceCloud`]), within the chunk's radius of its centre. What
//! the partial map lacks there (occlusion shadows, surfaces outside the
//! views so far, floor beyond a doorway) is what the model learns to move
//! points towards.
//!
//! Partial maps are cached on disk under a hash of everything that makes
//! them (the map-making fields of [`ObservationRecipe`], voxel size, scene
//! and seed), so a rerun or a resumed training does not regenerate them.

use std::path::{Path, PathBuf};

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::data::{Sample, SurfaceCloud};
use crate::anomaly::chunks::{Chunk, ScoreConfig, make_chunks, member_depth};
use crate::anomaly::geometry::ChunkFrame;
use crate::episode::{EpisodeConfig, Start, run_episode};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::map::{CpuVoxelMap, MapConfig, view_dir};
use crate::plan::blind_cone::{BLIND_CONE_MIN_DZ_M, in_blind_cones};
use crate::policy::registry::make_policy;
use crate::policy::{PolicyKind, PolicySpec};
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::scene::procedural::ApartmentSpec;
use crate::scene::starts::sample_starts;
use crate::scene::suite::TRAINING_SEED_BASE;
use crate::sensor::back_project::back_project_cpu;
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sim::noise::{DepthNoise, apply_depth_noise};
use crate::sim::render_cpu::render_depth_cpu;

/// How partial maps of a training scene are made. Magnitudes are in the
/// units named; the defaults are a first choice, to be set by validation
/// AUROC on proc-dev (issue 13), not tuned on proc-10.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationRecipe {
    /// Partial maps per training scene, each from its own start pose.
    pub maps_per_scene: usize,
    /// Frames per map, uniform in `[min, max]`.
    pub frames: [usize; 2],
    /// Fraction of maps that are spins in place; the others are random walks.
    pub spin_fraction: f32,
    /// Walk: metres moved between frames, and the largest yaw change per
    /// frame, degrees (uniform in ±).
    pub step_m: f32,
    pub turn_deg: f32,
    /// Camera pitch, uniform in ± this, degrees (SCAGE's views are 6-DoF).
    pub pitch_deg: f32,
    /// Fraction of maps observed with the depth-noise model (`--noise`).
    pub noise_fraction: f32,
    /// Chunks with fewer points are not used (a stray speck is not a scene).
    pub min_chunk_points: usize,
    /// Target: the complete surface within the chunk's radius, and, when
    /// this is above 0, only where it is within this many metres of an
    /// observed point (holes in and next to what was seen, not whole unseen
    /// sides of the chunk's sphere).
    pub target_margin_m: f32,
    /// What the model is trained to output on a partial-map chunk.
    pub target: ObservedTarget,
    /// [`ObservedTarget::Shift`]: a point's target shift points at the
    /// nearest unseen ground-truth surface sample, with length
    /// `shift_radius_m − d` for a sample `d` metres away (0 beyond), so |Δ|
    /// rises monotonically as unseen surface gets closer.
    pub shift_radius_m: f32,
    /// [`ObservedTarget::Shift`], beyond the paper: weigh a point's squared
    /// error by 1 − its depth in the chunk (its rank from the centre over
    /// the chunk's size), as `--combine weighted` weighs its |Δ| at scoring:
    /// the network's capacity goes where the scores come from, not to chunk
    /// edges whose neighbourhood is cut away.
    pub depth_weighted_loss: bool,
    /// Where a map's poses come from.
    pub trajectory: MapTrajectory,
    /// Draw a sample from a noisy map with probability `noise_fraction` and
    /// from a clean one otherwise, then a chunk uniformly within the class.
    /// Off (the shipped recipe), chunks are drawn uniformly over all maps,
    /// and noisy maps, whose speckle adds P̃ points, hold about three times
    /// the chunks of clean ones: 76 % of the shipped recipe's chunks.
    pub balance_noise: bool,
    /// Beyond the paper (None, the default: off). Shift targets: ground-truth
    /// surface inside the level camera's blind cones along the map's own
    /// trajectory, widened by this margin in metres, is not a target
    /// ([`crate::plan::blind_cone::in_blind_cones`], the test `scage+blind`
    /// applies at scoring time). The robot drives with its camera level,
    /// so a disk of floor of about 1.5 m radius around every position it
    /// passed is never seen; a prior that points at it sends the paper's
    /// loop back over the floor it drove on (docs/benchmarks.md, "The
    /// sensor's blind cones"). With this, the prior is taught that such a
    /// disk is not missing surface, and the paper's policy is left as it
    /// is. 0.3 m, the shift radius, by the same reasoning as `+blind`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub blind_target_margin_m: Option<f32>,
}

/// Where the poses of a training partial map come from.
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
pub enum MapTrajectory {
    /// Spins in place (`spin_fraction` of the maps) and random walks
    /// (`step_m`, `turn_deg`), with camera pitch (`pitch_deg`).
    #[default]
    Walk,
    /// The frontier policy's episode from the map's start pose, one frame
    /// per step, as `scripts/prior_eval.sh` builds its frontier maps: what
    /// exploration sees early on. On the validation apartments it mostly
    /// turns in place (about 16° a step) and travels 2–5 m in 100 steps.
    /// Needs a GPU context (llvmpipe will do): the episode runs the real
    /// loop. The map itself is then made from those poses like a walk's.
    Frontier,
}

/// The training target of an observed chunk.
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
pub enum ObservedTarget {
    /// The paper's: Chamfer distance to the complete surface of the chunk's
    /// region (within `target_margin_m` of an observed point when set).
    #[default]
    Surface,
    /// Beyond the paper: a per-point shift towards the nearest ground-truth
    /// surface the map has not seen, trained by mean squared error, so |Δ|
    /// learns "unseen surface is near" directly instead of as a by-product
    /// of reconstruction error (which also fires on thin structures).
    Shift,
    /// Beyond the paper: [`ObservedTarget::Shift`]'s direction, with the
    /// length `shift_radius_m` × the unseen share of the surface within
    /// `shift_radius_m` of the point (each sample weighted by
    /// `shift_radius_m − d`), so |Δ| says how much is missing nearby, not
    /// only how near the nearest missing sample is: the border of an unseen
    /// room or wall scores higher than the thin shadow of a chair leg.
    /// Why: min-max normalisation and τ = 0.5 keep points whose |Δ| is half
    /// the largest. With `Shift` that is every point within about half the
    /// radius of any unseen sample, whose connected components chain along
    /// every shadow border (docs/benchmarks.md, "The 12000-step default in
    /// exploration"). Measured on proc-dev and the validation apartments
    /// (section "An unseen-share training target"): no better exploration
    /// and a lower AUROC, so not the shipped recipe.
    UnseenShare,
}

impl ObservedTarget {
    /// Whether the target is a per-point shift trained by mean squared
    /// error (else Chamfer to a surface).
    pub fn is_shift(self) -> bool {
        matches!(self, Self::Shift | Self::UnseenShare)
    }
}

/// A GT surface sample counts as seen when a P̃ point lies within this
/// distance: 5 cm on clean depth (as `scage anomalies --evaluate` labels),
/// 10 cm on noisy depth, whose points scatter by a few centimetres (the
/// evaluation re-observes clean instead; the cache keeps only the noisy map).
const SEEN_CLEAN_M: f32 = 0.05;
const SEEN_NOISY_M: f32 = 0.10;

impl Default for ObservationRecipe {
    fn default() -> Self {
        Self {
            maps_per_scene: 6,
            frames: [1, 24],
            spin_fraction: 0.3,
            step_m: 0.25,
            turn_deg: 25.0,
            pitch_deg: 15.0,
            noise_fraction: 0.5,
            min_chunk_points: 256,
            target_margin_m: 0.0,
            target: ObservedTarget::Surface,
            shift_radius_m: 0.3,
            depth_weighted_loss: false,
            trajectory: MapTrajectory::Walk,
            balance_noise: false,
            blind_target_margin_m: None,
        }
    }
}

/// Clearance the walk keeps from surfaces ahead, metres.
const WALK_CLEARANCE_M: f32 = 0.4;

impl ObservationRecipe {
    /// Checks the recipe, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, why: String| Err(Error::invalid(field, why));
        if self.maps_per_scene == 0 {
            return bad("maps_per_scene", "expected at least 1".into());
        }
        if self.frames[0] == 0 || self.frames[0] > self.frames[1] {
            return bad(
                "frames",
                format!("{:?}: expected 1 <= min <= max", self.frames),
            );
        }
        for (field, v) in [
            ("spin_fraction", self.spin_fraction),
            ("noise_fraction", self.noise_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, format!("{v}: expected a fraction in [0, 1]"));
            }
        }
        for (field, v) in [
            ("step_m", self.step_m),
            ("turn_deg", self.turn_deg),
            ("pitch_deg", self.pitch_deg),
            ("target_margin_m", self.target_margin_m),
            ("shift_radius_m", self.shift_radius_m),
            (
                "blind_target_margin_m",
                self.blind_target_margin_m.unwrap_or(0.0),
            ),
        ] {
            if !v.is_finite() || v < 0.0 {
                return bad(field, format!("{v}: expected a finite value >= 0"));
            }
        }
        if self.blind_target_margin_m.is_some() && !self.target.is_shift() {
            return bad(
                "blind_target_margin_m",
                "applies to shift targets: expected target shift or unseen-share".into(),
            );
        }
        Ok(())
    }
}

/// The poses of one partial map: a spin at `start` or a random walk from it
/// that turns away from surfaces closer than [`WALK_CLEARANCE_M`] ahead.
fn trajectory(
    bvh: &FlatBvh,
    start: Pose,
    frames: usize,
    spin: bool,
    r: &ObservationRecipe,
    rng: &mut ChaCha8Rng,
) -> Vec<Pose> {
    let pitch = |rng: &mut ChaCha8Rng| (r.pitch_deg * rng.random_range(-1.0f32..=1.0)).to_radians();
    if spin {
        let span = std::f32::consts::TAU * rng.random_range(0.25f32..=1.0);
        return (0..frames)
            .map(|i| start.yaw_step(i, frames, span, pitch(rng)))
            .collect();
    }
    let mut pose = start;
    let mut out = Vec::with_capacity(frames);
    for _ in 0..frames {
        out.push(Pose::new(pose.position, pose.yaw_rad, pitch(rng)));
        let mut yaw = pose.yaw_rad + (r.turn_deg * rng.random_range(-1.0f32..=1.0)).to_radians();
        // Try up to 8 headings; stay (and only turn) if all are blocked.
        let mut moved = pose.position;
        for _ in 0..8 {
            let dir = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
            let blocked = bvh
                .cast_ray(pose.position, dir, r.step_m + WALK_CLEARANCE_M)
                .is_some();
            if !blocked {
                moved = pose.position + dir * r.step_m;
                break;
            }
            yaw += rng.random_range(0.5f32..=2.5);
        }
        pose = Pose::new(moved, yaw, 0.0);
    }
    out
}

/// The poses of the frontier policy's episode of `frames` steps from
/// `start` on clean depth, one per step (the episode may stop sooner when
/// it finds no frontier).
pub fn frontier_poses(
    ctx: &GpuContext,
    scene: &Scene,
    start: Pose,
    frames: usize,
    seed: u64,
) -> Result<Vec<Pose>> {
    let cfg = EpisodeConfig {
        step_budget: Some(frames as u32),
        seed,
        ..Default::default()
    };
    let mut policy = make_policy(&PolicySpec::new(PolicyKind::Frontier), None, &cfg.policies)?;
    let (result, _) = run_episode(
        ctx,
        scene,
        Start::Pose {
            pose: start,
            label: 0,
        },
        &cfg,
        policy.as_mut(),
        None,
    )?;
    Ok(result
        .records
        .iter()
        .map(|r| Pose::new(r.position, r.yaw_rad, r.pitch_rad))
        .collect())
}

/// The samples of `surface` outside the level camera's blind cones at the
/// positions of `poses`, widened by `margin_m`
/// ([`ObservationRecipe::blind_target_margin_m`]; the same test and
/// constants as `scage+blind`).
pub fn outside_blind_cones(surface: &[Vec3], poses: &[Pose], margin_m: f32) -> Vec<Vec3> {
    let cameras: Vec<Vec3> = poses.iter().map(|p| p.position).collect();
    let blind = in_blind_cones(
        surface,
        &cameras,
        Intrinsics::default().vfov_rad(),
        margin_m,
        BLIND_CONE_MIN_DZ_M,
    );
    surface
        .iter()
        .zip(blind)
        .filter(|(_, b)| !b)
        .map(|(p, _)| *p)
        .collect()
}

/// P̃ positions and where each was seen from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObservedPoints {
    /// World frame, metres, voxel order.
    pub positions: Vec<Vec3>,
    /// Mean sensor position of each point's returns, world frame, metres.
    pub seen_from: Vec<Vec3>,
}

/// The P̃ (voxel order) of one partial map of `scene` seen along
/// `poses`: rendered, optionally noised, back-projected and integrated by
/// the CPU twins of the episode's kernels.
pub fn observe(
    bvh: &FlatBvh,
    poses: &[Pose],
    map_config: MapConfig,
    noise: Option<(DepthNoise, u64)>,
) -> Result<ObservedPoints> {
    let intrinsics = Intrinsics::default();
    let mut map = CpuVoxelMap::new(map_config)?;
    for (i, pose) in poses.iter().enumerate() {
        let frame = render_depth_cpu(bvh, &intrinsics, &[pose.world_from_camera()])?
            .pop()
            .expect("one pose, one frame");
        let frame = match &noise {
            Some((n, seed)) => apply_depth_noise(&frame, n, *seed, i as u64)?,
            None => frame,
        };
        let ends = back_project_cpu(std::slice::from_ref(&frame), true)?;
        map.integrate_frame(&ends, pose.position)?;
    }
    let surface = map.surface_points();
    Ok(ObservedPoints {
        positions: surface.iter().map(|p| p.position).collect(),
        seen_from: surface.iter().map(|p| p.seen_from).collect(),
    })
}

/// The generator of sample `index` of the stream seeded `seed`.
fn stream_rng(seed: u64, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// FNV-1a: a hash that stays the same across Rust versions (cache keys).
fn stable_hash(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// One partial map and its chunks.
pub struct PartialMap {
    /// Index of the scene's [`SurfaceCloud`] in [`ObservedData::clouds`].
    pub scene: usize,
    pub noisy: bool,
    pub points: Vec<Vec3>,
    /// Per point, the mean sensor position its returns came from (world
    /// frame, metres; `SurfacePoint::seen_from`).
    pub seen_from: Vec<Vec3>,
    /// The camera poses the map was seen from; empty for a map read from
    /// the cache unless the recipe's blind-cone target needed them again.
    pub poses: Vec<Pose>,
    /// Chunks with at least `min_chunk_points` members.
    pub chunks: Vec<Chunk>,
    /// Per point, the target shift of [`ObservedTarget::Shift`] or
    /// [`ObservedTarget::UnseenShare`] (world frame, metres); empty for the
    /// surface target.
    pub shift: Vec<Vec3>,
}

/// The samples of a ground-truth surface that no map point covers within
/// `seen_m`, with their k-d tree: what both shift targets point at.
struct UnseenSurface {
    samples: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
}

impl UnseenSurface {
    /// None when there are no map points or every sample is seen (then
    /// every target shift is zero).
    fn new(surface: &[Vec3], points: &[Vec3], seen_m: f32) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let samples = crate::sim::ground_truth::unseen_samples(surface, points, seen_m);
        if samples.is_empty() {
            return None;
        }
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&samples).expect("non-empty");
        Some(Self { samples, tree })
    }

    /// Per point, the shift towards the nearest unseen sample with length
    /// `radius_m − d` ([`shift_towards_unseen`]).
    fn shift_towards(&self, points: &[Vec3], radius_m: f32) -> Vec<Vec3> {
        points
            .iter()
            .map(|p| {
                let n = self
                    .tree
                    .query(&p.to_array())
                    .nearest_one::<SquaredEuclidean<f32>>()
                    .execute();
                let d = n.distance.sqrt();
                if d >= radius_m || d == 0.0 {
                    return Vec3::ZERO;
                }
                let u = Vec3::from_array(self.samples[n.item as usize]);
                (u - *p) / d * (radius_m - d)
            })
            .collect()
    }
}

/// Per point of `points`, the shift towards the nearest sample of
/// `surface` that no point of `points` covers within `seen_m`: length
/// `radius_m − d` at distance `d`, zero when none is nearer than `radius_m`.
pub fn shift_towards_unseen(
    surface: &[Vec3],
    points: &[Vec3],
    seen_m: f32,
    radius_m: f32,
) -> Vec<Vec3> {
    match UnseenSurface::new(surface, points, seen_m) {
        Some(unseen) => unseen.shift_towards(points, radius_m),
        None => vec![Vec3::ZERO; points.len()],
    }
}

/// Per point of `points`, the direction of [`shift_towards_unseen`] with
/// length `radius_m` × the unseen share of the surface near the point: over
/// the samples of `surface` within `radius_m`, each weighted by
/// `radius_m − d`, the weight of those that no point covers within `seen_m`
/// over the weight of all. Zero where no unseen sample is within `radius_m`.
/// `surface` is voxel-downsampled like P̃, so a share is one of area.
pub fn shift_by_unseen_share(
    surface: &[Vec3],
    points: &[Vec3],
    seen_m: f32,
    radius_m: f32,
) -> Vec<Vec3> {
    let Some(unseen) = UnseenSurface::new(surface, points, seen_m) else {
        return vec![Vec3::ZERO; points.len()];
    };
    let all: Vec<[f32; 3]> = surface.iter().map(|p| p.to_array()).collect();
    let all = ImmutableKdTree::<f32, 3>::new_from_slice(&all).expect("non-empty");
    let weight = |tree: &ImmutableKdTree<f32, 3>, p: Vec3| -> f32 {
        tree.query(&p.to_array())
            .within::<SquaredEuclidean<f32>>(radius_m * radius_m)
            .unsorted()
            .execute()
            .iter()
            .map(|n| radius_m - n.distance.sqrt())
            .sum()
    };
    points
        .iter()
        .zip(unseen.shift_towards(points, radius_m))
        .map(|(&p, t)| {
            if t == Vec3::ZERO {
                return t;
            }
            let total = weight(&all, p);
            let share = if total > 0.0 {
                (weight(&unseen.tree, p) / total).min(1.0)
            } else {
                0.0
            };
            t.normalize_or_zero() * radius_m * share
        })
        .collect()
}

/// Partial maps of training scenes and the deterministic sample stream over them.
pub struct ObservedData {
    pub clouds: Vec<SurfaceCloud>,
    pub maps: Vec<PartialMap>,
    pub recipe: ObservationRecipe,
    /// The chunking of scoring (chunk size, grid, overlapping or tiled),
    /// so training chunks are cut as inference cuts P̃.
    pub score: ScoreConfig,
    pub voxel_m: f32,
}

/// The cache file of map `k` of a scene, under `dir/<hash of recipe,
/// voxel, chunk size and scene>/`.
fn cache_path(
    dir: &Path,
    recipe: &ObservationRecipe,
    voxel_m: f32,
    scene_key: &str,
    k: usize,
) -> PathBuf {
    // Only what makes the maps: sample-time settings share the cache. The
    // exhaustive pattern makes a new recipe field a compile error here until
    // it is put in the key or named as sample-time.
    let ObservationRecipe {
        maps_per_scene,
        frames,
        spin_fraction,
        step_m,
        turn_deg,
        pitch_deg,
        noise_fraction,
        min_chunk_points: _,
        target_margin_m: _,
        target: _,
        shift_radius_m: _,
        depth_weighted_loss: _,
        balance_noise: _,
        blind_target_margin_m: _,
        trajectory,
    } = *recipe;
    let mut key = serde_json::json!({
        "maps_per_scene": maps_per_scene,
        "frames": frames,
        "spin_fraction": spin_fraction,
        "step_m": step_m,
        "turn_deg": turn_deg,
        "pitch_deg": pitch_deg,
        "noise_fraction": noise_fraction,
        "voxel_m": voxel_m,
        "scene": scene_key,
        // 2: position and seen-from per point (1 held positions only).
        "format": 2,
    });
    // Walks keep the key they had before trajectories had a name, so
    // existing caches stay valid.
    if trajectory != MapTrajectory::Walk {
        key["trajectory"] = serde_json::to_value(trajectory).expect("enum serialises");
    }
    let h = stable_hash(key.to_string().as_bytes());
    dir.join(format!("{h:016x}"))
        .join(format!("map_{k:03}.f32"))
}

/// Bytes per cached point: position, then seen-from, little-endian f32.
const CACHED_POINT_BYTES: usize = 24;

fn read_points(path: &Path) -> Result<Option<ObservedPoints>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    if bytes.len() % CACHED_POINT_BYTES != 0 {
        return Err(Error::invalid(
            path.display().to_string(),
            format!(
                "{} bytes: expected x, y, z and seen-from x, y, z little-endian f32 per point (delete the file to regenerate it)",
                bytes.len()
            ),
        ));
    }
    let f = |c: &[u8], i: usize| f32::from_le_bytes(c[i..i + 4].try_into().expect("4 bytes"));
    let mut out = ObservedPoints::default();
    for c in bytes.chunks_exact(CACHED_POINT_BYTES) {
        out.positions.push(Vec3::new(f(c, 0), f(c, 4), f(c, 8)));
        out.seen_from.push(Vec3::new(f(c, 12), f(c, 16), f(c, 20)));
    }
    Ok(Some(out))
}

fn write_points(path: &Path, points: &ObservedPoints) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    let bytes: Vec<u8> = points
        .positions
        .iter()
        .zip(&points.seen_from)
        .flat_map(|(p, s)| p.to_array().into_iter().chain(s.to_array()))
        .flat_map(f32::to_le_bytes)
        .collect();
    crate::export::write_atomic(path, &bytes)
}

impl ObservedData {
    /// An empty set for chunks cut as `score` cuts them, maps at `voxel_m`.
    pub fn new(recipe: ObservationRecipe, score: ScoreConfig, voxel_m: f32) -> Result<Self> {
        recipe.validate()?;
        Ok(Self {
            clouds: Vec::new(),
            maps: Vec::new(),
            recipe,
            score,
            voxel_m,
        })
    }

    /// Observes `scene` `maps_per_scene` times (seeded by `seed`), reading
    /// and writing the partial maps in `cache` when given. `episodes` runs
    /// the frontier episodes of [`MapTrajectory::Frontier`].
    pub fn add_scene(
        &mut self,
        scene: &Scene,
        seed: u64,
        cache: Option<&Path>,
        episodes: Option<&GpuContext>,
    ) -> Result<()> {
        let cloud = SurfaceCloud::from_scene(scene, self.voxel_m, seed)?;
        let bvh = FlatBvh::build(&scene.mesh)?;
        let r = self.recipe;
        let map_config = MapConfig {
            voxel_size_m: self.voxel_m,
            ..Default::default()
        };
        let mut starts: Option<Vec<Pose>> = None;
        let scene_index = self.clouds.len();
        for k in 0..r.maps_per_scene {
            let mut rng = ChaCha8Rng::seed_from_u64(
                seed ^ (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let noisy = rng.random_bool(r.noise_fraction as f64);
            let path = cache
                .map(|d| cache_path(d, &r, self.voxel_m, &format!("{}#{seed}", scene.name), k));
            let cached = match &path {
                Some(p) => read_points(p)?,
                None => None,
            };
            // A cached map needs its poses again only for the blind-cone
            // target; they come from the same generator draws, in the same order.
            let poses = if cached.is_none() || r.blind_target_margin_m.is_some() {
                let starts = match &mut starts {
                    Some(s) => s,
                    None => starts.insert(sample_starts(
                        scene,
                        &bvh,
                        r.maps_per_scene,
                        seed,
                        &Default::default(),
                    )?),
                };
                let frames = rng.random_range(r.frames[0]..=r.frames[1]);
                let spin = rng.random_bool(r.spin_fraction as f64);
                match r.trajectory {
                    MapTrajectory::Walk => trajectory(&bvh, starts[k], frames, spin, &r, &mut rng),
                    MapTrajectory::Frontier => {
                        let ctx = episodes.ok_or_else(|| {
                            Error::invalid(
                                "--map-trajectory",
                                "frontier runs the frontier policy's episodes and needs a GPU context (a CPU rasteriser such as llvmpipe will do)",
                            )
                        })?;
                        frontier_poses(ctx, scene, starts[k], frames, seed ^ k as u64)?
                    }
                }
            } else {
                Vec::new()
            };
            let observed = match cached {
                Some(observed) => observed,
                None => {
                    let noise = noisy.then(|| (DepthNoise::default(), rng.random::<u64>()));
                    let observed = observe(&bvh, &poses, map_config, noise)?;
                    if let Some(p) = &path {
                        write_points(p, &observed)?;
                    }
                    observed
                }
            };
            let ObservedPoints {
                positions: points,
                seen_from,
            } = observed;
            let chunks = make_chunks(&points, &self.score)
                .into_iter()
                .filter(|c| c.members.len() >= r.min_chunk_points)
                .collect();
            // The target surface: the whole cloud, or (blind-cone target) a
            // filtered copy; the default path copies nothing.
            let outside_cones;
            let surface: &[Vec3] = match r.blind_target_margin_m {
                Some(margin) => {
                    outside_cones = outside_blind_cones(&cloud.points, &poses, margin);
                    &outside_cones
                }
                None => &cloud.points,
            };
            let shift = match r.target {
                ObservedTarget::Surface => Vec::new(),
                ObservedTarget::Shift => shift_towards_unseen(
                    surface,
                    &points,
                    if noisy { SEEN_NOISY_M } else { SEEN_CLEAN_M },
                    r.shift_radius_m,
                ),
                ObservedTarget::UnseenShare => shift_by_unseen_share(
                    surface,
                    &points,
                    if noisy { SEEN_NOISY_M } else { SEEN_CLEAN_M },
                    r.shift_radius_m,
                ),
            };
            self.maps.push(PartialMap {
                scene: scene_index,
                noisy,
                points,
                seen_from,
                poses,
                chunks,
                shift,
            });
        }
        self.clouds.push(cloud);
        Ok(())
    }

    /// `n` procedural training apartments (seeds from
    /// [`TRAINING_SEED_BASE`], as the corrupted stream uses), observed.
    pub fn procedural(
        n: usize,
        recipe: ObservationRecipe,
        score: ScoreConfig,
        voxel_m: f32,
        cache: Option<&Path>,
        episodes: Option<&GpuContext>,
    ) -> Result<Self> {
        let mut data = Self::new(recipe, score, voxel_m)?;
        let bar = crate::progress::progress(n as u64, "observing training scenes");
        for i in 0..n as u64 {
            let seed = TRAINING_SEED_BASE + i;
            let scene = Scene::from_spec(
                &format!("proc:seed={seed}"),
                &ApartmentSpec::random(seed),
                0,
            )?;
            data.add_scene(&scene, seed, cache, episodes)?;
            bar.inc(1);
            crate::progress::log_if_hidden(&bar, || {
                format!(
                    "observed training apartment {}/{n} ({} chunks so far, {:.0} s)",
                    i + 1,
                    data.chunk_count(),
                    bar.elapsed().as_secs_f64()
                )
            });
        }
        bar.finish_and_clear();
        let [clean, noisy] = data.chunk_counts_by_noise();
        let drawn = match recipe.balance_noise {
            true => format!(
                "a noisy map's chunk is drawn with probability {}",
                recipe.noise_fraction
            ),
            false => "chunks are drawn uniformly".to_string(),
        };
        eprintln!(
            "scage: observed {n} training apartments: {clean} chunks from clean maps, {noisy} from noisy ones ({drawn})"
        );
        Ok(data)
    }

    /// The (map, chunk) indices sample `index` of the stream is cut from.
    pub fn picked(&self, seed: u64, index: u64) -> (usize, usize) {
        self.pick(&mut stream_rng(seed, index))
    }

    /// Draws a (map, chunk) pair: uniformly over all chunks, or with
    /// [`ObservationRecipe::balance_noise`] first clean or noisy by
    /// `noise_fraction` (when both classes have chunks). Needs a chunk.
    fn pick(&self, rng: &mut ChaCha8Rng) -> (usize, usize) {
        let counts = self.chunk_counts_by_noise();
        let class = match self.recipe.balance_noise && counts.iter().all(|&c| c > 0) {
            true => Some(rng.random_bool(self.recipe.noise_fraction as f64)),
            false => None,
        };
        let total = class.map_or(counts[0] + counts[1], |noisy| counts[noisy as usize]);
        let mut pick = rng.random_range(0..total);
        for (i, m) in self.maps.iter().enumerate() {
            if class.is_some_and(|noisy| m.noisy != noisy) {
                continue;
            }
            if pick < m.chunks.len() {
                return (i, pick);
            }
            pick -= m.chunks.len();
        }
        unreachable!("pick < total")
    }

    /// Chunks over the clean maps and over the noisy ones: without
    /// [`ObservationRecipe::balance_noise`] the stream draws chunks
    /// uniformly, so this is the mix training sees.
    pub fn chunk_counts_by_noise(&self) -> [usize; 2] {
        let mut out = [0; 2];
        for m in &self.maps {
            out[m.noisy as usize] += m.chunks.len();
        }
        out
    }

    /// Observes every mesh file (.glb/.gltf/.ply/.obj) in `dir`; a mesh
    /// without start poses gets sampled ones (`scage scene starts`).
    pub fn add_folder(
        &mut self,
        dir: &Path,
        cache: Option<&Path>,
        episodes: Option<&GpuContext>,
    ) -> Result<usize> {
        let files = crate::scene::load::mesh_files(dir)?;
        for (i, f) in files.iter().enumerate() {
            let scene = Scene::from_file(f, &Default::default())?;
            self.add_scene(&scene, i as u64, cache, episodes)?;
        }
        Ok(files.len())
    }

    /// Chunks over all maps.
    pub fn chunk_count(&self) -> usize {
        self.maps.iter().map(|m| m.chunks.len()).sum()
    }

    /// Sample `index` of the stream: same index, same sample. The input is
    /// a chunk of a partial map, the target the scene's complete surface
    /// within the chunk's radius (one voxel more, so surface at the rim
    /// counts); both in the chunk frame with the same random quarter turn
    /// and mirror.
    pub fn sample(&self, seed: u64, index: u64) -> Result<Sample> {
        let total = self.chunk_count();
        if total == 0 {
            return Err(Error::invalid(
                "observed training data",
                "no partial map has a chunk of at least min_chunk_points points",
            ));
        }
        let mut rng = stream_rng(seed, index);
        let (m, c) = self.pick(&mut rng);
        let (map, chunk) = (&self.maps[m], &self.maps[m].chunks[c]);
        let center = map.points[chunk.center];
        let world: Vec<Vec3> = chunk.members.iter().map(|&m| map.points[m]).collect();
        let (turns, mirror) = (rng.random_range(0..4), rng.random_bool(0.5));
        let frame = ChunkFrame::new(center, self.voxel_m, turns, mirror);
        let input = frame.points(&world);
        let view_dirs: Vec<Vec3> = chunk
            .members
            .iter()
            .map(|&m| frame.direction(view_dir(map.points[m], map.seen_from[m])))
            .collect();
        if self.recipe.target.is_shift() {
            // The shift turns and mirrors with the chunk: move the shifted
            // points into the chunk frame and subtract.
            let moved: Vec<Vec3> = chunk
                .members
                .iter()
                .map(|&m| map.points[m] + map.shift[m])
                .collect();
            let moved = frame.points(&moved);
            let shift = moved.iter().zip(&input).map(|(m, i)| *m - *i).collect();
            let point_weights = if self.recipe.depth_weighted_loss {
                (0..input.len())
                    .map(|i| 1.0 - member_depth(i, input.len()))
                    .collect()
            } else {
                Vec::new()
            };
            return Ok(Sample {
                input,
                view_dirs,
                target: Vec::new(),
                target_shift: Some(shift),
                point_weights,
            });
        }
        let radius = world.iter().map(|p| p.distance(center)).fold(0.0, f32::max) + self.voxel_m;
        let mut target_world = self.clouds[map.scene].within(center, radius);
        if self.recipe.target_margin_m > 0.0 && !world.is_empty() {
            let pts: Vec<[f32; 3]> = world.iter().map(|p| p.to_array()).collect();
            let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&pts).expect("non-empty");
            let m2 = self.recipe.target_margin_m.powi(2);
            target_world.retain(|t| {
                tree.query(&t.to_array())
                    .nearest_one::<SquaredEuclidean<f32>>()
                    .execute()
                    .distance
                    <= m2
            });
        }
        Ok(Sample {
            input,
            view_dirs,
            target: frame.points(&target_world),
            target_shift: None,
            point_weights: Vec::new(),
        })
    }
}
