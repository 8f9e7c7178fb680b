//! The command line's flags (clap). Parsing only: each flag's meaning is
//! documented here, what a command does is in `jobs`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::gpu::context;
use crate::scene::load::{LoadOptions, UpAxis};
use crate::scene::{FreeSpaceRule, Scene};
use crate::sensor::camera::{self, Intrinsics};
use crate::{Error, Result};

/// SCAGE: scene-anomaly guided exploration with a GPU depth/mapping pipeline.
///
/// Scenes are named as a mesh file (.glb/.gltf/.ply/.obj), `proc:NAME` for a
/// named procedural scene (see `scage scene list`) or `proc:seed=N`.
/// World frame: +Z up, metres.
#[derive(Parser)]
#[command(name = "scage", version, about, long_about)]
pub struct Cli {
    /// GPU adapter to use: case-insensitive substring of its name (see `scage adapters`).
    #[arg(long, global = true, env = context::ADAPTER_ENV)]
    pub adapter: Option<String>,
    /// GPU backends to consider: vulkan, gl, metal, dx12 or all (comma separated).
    #[arg(long, global = true, env = context::BACKEND_ENV)]
    pub backend: Option<String>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// List the GPU adapters wgpu can see.
    Adapters,
    /// Generate, inspect and export scenes.
    #[command(subcommand)]
    Scene(SceneCommand),
    /// Render depth images (16-bit mm PNG + colour PNG) and world points (PLY).
    Render(RenderArgs),
    /// Integrate rendered frames into the voxel map; write the map (PLY, OctoMap .bt,
    /// top-down PNG) and metrics (coverage curve, Chamfer).
    Map(MapArgs),
    /// Train Δ-Net on procedural apartments (and mesh folders); checkpoints, resume, loss curve.
    Train(TrainArgs),
    /// Measure a model's |Δ| on complete training apartments and write it into the
    /// weights' sidecar JSON (`complete_q99_m`), the scale of `--normalisation calibrated`.
    Calibrate(CalibrateArgs),
    /// Score a partial map of a scene with Δ-Net: anomaly PLY, per-view anomaly images,
    /// encoder-feature PCA, and optionally AUROC against unobserved GT surface.
    Anomalies(AnomalyArgs),
    /// Run one exploration episode (SCAGE or a baseline) and write its metrics and images.
    Explore(ExploreArgs),
    /// One planning iteration on the map of a real sensor log: ranked candidate
    /// views as JSON and a top-down picture (what a robot calls between moves).
    NextView(NextViewArgs),
    /// Measure throughput, GPU kernels beside their CPU twins.
    #[command(subcommand)]
    Profile(ProfileCommand),
    /// Benchmark policies over a suite (scenes × start poses × runs); resumable,
    /// shardable; writes report.md/csv/json. `bench merge` / `report` / `compare` below.
    Bench(BenchArgs),
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: Option<BenchCommand>,
    #[command(flatten)]
    pub run: BenchRunArgs,
}

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Copy the finished episodes of shard folders into --out and write the report.
    Merge {
        /// Shard output folders (each with episodes/).
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
    /// Rewrite report.md/csv/json from the episodes in --out.
    Report {
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
    /// Paired differences between two bench folders (two priors, two
    /// versions): episodes with the same scene, start and seed; prints a
    /// markdown table per pair and scene.
    Compare {
        /// Folder A (a bench --out folder with episodes/).
        a: PathBuf,
        /// Folder B.
        b: PathBuf,
        /// A_LABEL=B_LABEL, repeatable (e.g. 'scage*=scage', 'scage=nbvp');
        /// default: every policy label in both folders against itself.
        #[arg(long = "pair")]
        pairs: Vec<String>,
        /// Also write the table to this markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Args)]
pub struct BenchRunArgs {
    /// proc-10, a suite .json file (scenes, start poses, budgets) or a folder of meshes.
    #[arg(long, default_value = "proc-10")]
    pub suite: String,
    /// Comma-separated policies: scage, frontier, nbvp, scage[s], scage[s/d], scage[g/d],
    /// scage+lookahead, SCAGE's with, in this order, +cal (calibrated score),
    /// +blend (a point's |Δ| blended over its chunks by depth instead of the
    /// largest), +split (anomaly clusters wider than 1 m split into balls)
    /// and +blind (the blind cones of the driven path left out) or +blindmask
    /// (the same points set to 0 under the scale of all of P̃), all
    /// beyond the paper; a trailing * runs it on noisy depth (e.g. scage*,
    /// scage+blend+blind*).
    #[arg(long, default_value = "scage,frontier,nbvp")]
    pub policies: String,
    /// Also run the utility ablations (scage[s], scage[s/d], scage[g/d], scage+lookahead).
    #[arg(long)]
    pub ablations: bool,
    /// Start poses per scene (the first K of each scene's list).
    #[arg(long, default_value_t = 3)]
    pub starts: usize,
    /// Runs (seeds) per scene, policy and start.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Frames per episode (default: each scene's step budget).
    #[arg(long)]
    pub steps: Option<u32>,
    /// Run every N-th episode, offset i: `i/N` (default from SLURM_ARRAY_TASK_ID/COUNT).
    #[arg(long)]
    pub shard: Option<String>,
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Resume into --out even where its finished episodes were written by
    /// another version of scage (by default that is an error: the report
    /// would compare episodes of different code).
    #[arg(long)]
    pub mixed_versions: bool,
}

#[derive(Args, Clone)]
pub struct ModelArgs {
    /// Δ-Net weights (.bpk with its .json sidecar); default: the embedded shipped weights.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Further Δ-Net weights (.bpk, comma-separated) of the same preset and
    /// data recipe as --weights; a point's |Δ| in a chunk is the mean over
    /// all the networks (beyond the paper: an ensemble, e.g. of training
    /// seeds; default: none, the paper's single network).
    #[arg(long, value_delimiter = ',')]
    pub ensemble_weights: Vec<PathBuf>,
    /// Burn backend for Δ-Net: auto (wgpu on a hardware GPU, else flex), flex or wgpu.
    #[arg(long, value_enum, default_value = "auto")]
    pub nn_backend: crate::anomaly::backend::NnBackend,
}

/// Which P̃ points the prior scores (`map::surface_filter`; default: all, the paper's P̃).
#[derive(Args)]
pub struct SurfaceFilterArgs {
    /// Score only P̃ points whose voxel is occupied now (drops returns that
    /// later rays carved as free).
    #[arg(long)]
    pub occupied_only: bool,
    /// Score only P̃ points built from at least this many returns (default
    /// 0: all; given, it wins over a `--policy-config` field).
    #[arg(long)]
    pub min_returns: Option<u32>,
}

/// How Δ-Net scores P̃ (`anomaly::chunks::ScoreConfig`). Every flag is
/// optional: one given on the command line, even at its default value, wins
/// over the same field of a `--policy-config`; one left out keeps the
/// file's field (or `ScoreConfig`'s default without a file).
#[derive(Args)]
pub struct ScoringArgs {
    /// How SCAGE cuts P̃ into Δ-Net chunks: overlapping (a point's |Δ| is
    /// its largest over the chunks it is in; the default) or tiled (from
    /// the one chunk whose core holds it: no chunk seams).
    #[arg(long, value_enum)]
    pub chunking: Option<crate::anomaly::chunks::Chunking>,
    /// |Δ| to score: min-max over P̃ (the paper's; the default), or
    /// calibrated (|Δ| over twice the weights' 99th percentile on complete
    /// surface, so a complete map stays below τ = 0.5; needs weights with a
    /// calibration).
    #[arg(long, value_enum)]
    pub normalisation: Option<crate::anomaly::chunks::Normalisation>,
    /// Replace each point's |Δ| by its mean over the P̃ points within this
    /// radius, metres, before normalising (beyond the paper; default: none).
    #[arg(long, value_parser = positive_metres)]
    pub smooth_radius_m: Option<f32>,
    /// Test-time augmentation (beyond the paper): score each chunk in K of
    /// the 8 quarter-turn/mirror frames training uses and average |Δ|
    /// (default 1: the paper's single pass; K costs K times the network
    /// work).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=8))]
    pub augmentations: Option<u8>,
    /// Overlapping chunks: a point's |Δ| over the chunks it is in, as the
    /// largest (max, the paper's; the default), from the chunk it lies
    /// deepest in (interior: no seams), or weighted towards chunk middles
    /// (weighted).
    #[arg(long, value_enum)]
    pub combine: Option<crate::anomaly::chunks::Combine>,
}

/// A finite length above zero, metres.
fn positive_metres(s: &str) -> std::result::Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a length above 0 in metres, got {s:?}")),
    }
}

impl ScoringArgs {
    pub fn config(&self) -> crate::anomaly::chunks::ScoreConfig {
        self.apply_to(Default::default())
    }

    /// `base` with every flag that was given put in, so flags on the
    /// command line win over a `--policy-config` field by field.
    pub fn apply_to(
        &self,
        base: crate::anomaly::chunks::ScoreConfig,
    ) -> crate::anomaly::chunks::ScoreConfig {
        let mut c = base;
        c.chunking = self.chunking.unwrap_or(c.chunking);
        c.normalisation = self.normalisation.unwrap_or(c.normalisation);
        c.smooth_radius_m = self.smooth_radius_m.or(c.smooth_radius_m);
        c.augmentations = self.augmentations.map_or(c.augmentations, usize::from);
        c.combine = self.combine.unwrap_or(c.combine);
        c
    }
}

impl SurfaceFilterArgs {
    pub fn filter(&self) -> crate::map::surface_filter::SurfaceFilter {
        self.apply_to(Default::default())
    }

    /// `base` with the flags that were given put in, field by field.
    pub fn apply_to(
        &self,
        base: crate::map::surface_filter::SurfaceFilter,
    ) -> crate::map::surface_filter::SurfaceFilter {
        crate::map::surface_filter::SurfaceFilter {
            occupied_only: base.occupied_only || self.occupied_only,
            min_returns: self.min_returns.unwrap_or(base.min_returns),
        }
    }
}

#[derive(Args)]
pub struct AnomalyArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Views building the partial map, x,y,z[,yaw_deg[,pitch_deg]]; default: --spin views at start pose 0.
    #[arg(long = "pose", allow_hyphen_values = true)]
    pub poses: Vec<String>,
    /// Views over half a turn when no --pose is given.
    #[arg(long, default_value_t = 4)]
    pub spin: usize,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Compute AUROC of the scores (and baselines) at finding unobserved GT surface.
    #[arg(long)]
    pub evaluate: bool,
    /// Encoder level for the PCA feature dump (0 = finest); omit to skip.
    #[arg(long)]
    pub pca_level: Option<usize>,
    #[command(flatten)]
    pub scoring: ScoringArgs,
    /// Build the partial map from noisy depth (the model of `explore
    /// --noise`, seeded by --seed); the labels still come from the clean
    /// ground truth.
    #[arg(long)]
    pub noise: bool,
    #[command(flatten)]
    pub surface: SurfaceFilterArgs,
    #[command(flatten)]
    pub log: LogArgs,
    /// With --frames: anomaly images splatted into this many of the log's
    /// camera views, evenly spaced from the first to the last.
    #[arg(long, default_value_t = 4)]
    pub log_views: usize,
    /// Seed of the GT surface samples and of the depth noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "out/anomalies")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct ExploreArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Policy: scage, frontier or nbvp.
    #[arg(long, value_enum, default_value = "scage")]
    pub policy: crate::policy::PolicyKind,
    /// SCAGE utility: g*s/d (paper), g/d, s/d or s.
    #[arg(long, value_enum, default_value = "g*s/d")]
    pub utility: crate::plan::utility::UtilityKind,
    /// SCAGE two-step lookahead with discount γ.
    #[arg(long)]
    pub lookahead: Option<f64>,
    /// SCAGE leaves P̃ points in the level camera's blind cones along the
    /// path driven so far (the floor disk under it, the ceiling above it)
    /// out of the anomalies: policy scage+blind, beyond the paper.
    #[arg(long)]
    pub blind_cones: bool,
    /// With the blind cones left out, keep the min-max scale over all of P̃
    /// and only set the blind points to 0: policy scage+blindmask, a
    /// diagnostic twin of scage+blind (implies --blind-cones).
    #[arg(long)]
    pub blind_keep_scale: bool,
    /// SCAGE splits anomaly clusters wider than 1 m into balls around their
    /// strongest points, so each view looks at a local anomaly from about
    /// 1.25 m: policy scage+split, beyond the paper.
    #[arg(long)]
    pub split_clusters: bool,
    /// SCAGE moves a view that fails validation (robot not in known-free
    /// space, or no line of sight) to the first fallback position on the
    /// same anchor that passes: the standoff ×1–2 along the normal, halfway
    /// to, or along where the anchor was seen from. Policy scage+relocate,
    /// beyond the paper (which drops such views).
    #[arg(long)]
    pub relocate_views: bool,
    /// SCAGE takes no view whose information gain is zero as a target,
    /// going on to the relaxed thresholds instead: policy scage+gain,
    /// beyond the paper (whose utility g·s̄/d is 0 for such a view).
    #[arg(long)]
    pub require_gain: bool,
    /// When the view SCAGE chose would see less than 1 m³ of unknown
    /// volume, or it finds none, SCAGE takes the frontier policy's target
    /// for that iteration: policy scage+frontier, beyond the paper.
    #[arg(long)]
    pub frontier_fallback: bool,
    /// Index of the scene's start pose (a mesh without listed starts gets
    /// 3 sampled ones, as `scage scene starts` prints them).
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Start here instead: x,y,z[,yaw_deg] in metres/degrees (world frame).
    #[arg(long, allow_hyphen_values = true, conflicts_with = "start")]
    pub start_pose: Option<String>,
    /// Seed of the episode (planning, noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frames to capture (default: the scene's step budget).
    #[arg(long)]
    pub steps: Option<u32>,
    /// Noisy depth (monocular-estimate model), the paper's SCAGE* variant.
    #[arg(long)]
    pub noise: bool,
    /// Scale each frame onto the map before integrating it by the median
    /// ratio of the map's P̃ points to the frame's depths where both see
    /// the same surface, --align-strength of it applied (label suffix
    /// +align, beyond the paper; for depth whose frame-wide scale is off,
    /// such as --noise).
    #[arg(long)]
    pub align_depth: bool,
    /// With --align-depth: tiles per image side, each with its own median
    /// where it has enough samples (1: one factor per frame).
    #[arg(long, default_value_t = crate::map::depth_align::DepthAlignConfig::default().tiles)]
    pub align_tiles: u32,
    /// With --align-depth: fraction of the measured correction applied (in
    /// log space; 1 = make the frame agree with the map).
    #[arg(long, default_value_t = crate::map::depth_align::DepthAlignConfig::default().strength)]
    pub align_strength: f32,
    /// With --align-depth: largest |z_map / z_frame − 1| of a sample.
    #[arg(long, default_value_t = crate::map::depth_align::DepthAlignConfig::default().max_rel_error)]
    pub align_gate: f32,
    #[command(flatten)]
    pub sensor_model: SensorModelArgs,
    /// The box the robot is told to explore, xmin,ymin,zmin,xmax,ymax,zmax
    /// in metres (default: the scene's explorable bounds). Planners take the
    /// floor height and their grid's extent from it.
    #[arg(long, allow_hyphen_values = true)]
    pub explore_box: Option<String>,
    /// Chamfer distance every N steps in `steps.csv` and `coverage.png`
    /// (and always at the end); default: at 1/4, 1/2, 3/4 of the budget and
    /// at the end (each costs a nearest-neighbour pass over the whole map).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub chamfer_every: Option<u32>,
    /// Write the scored P̃ of every SCAGE iteration to anomalies/
    /// (anomaly_NNN.ply), with its clusters and ranked views (plan_NNN.json).
    #[arg(long)]
    pub dump_anomalies: bool,
    /// Policy settings as a suite file's `policy_config` (any subset of the
    /// fields of `scage`, `frontier`, `nbvp`): a JSON file or inline JSON,
    /// e.g. '{"scage": {"views": {"relocate": true}}}'. The scoring and P̃
    /// filter flags given apply on top of it, field by field.
    #[arg(long)]
    pub policy_config: Option<String>,
    /// Depth renderer: auto (the CPU twin on a CPU rasteriser such as
    /// llvmpipe, where it is faster; the GPU kernel on a hardware GPU), gpu or cpu.
    #[arg(long, value_enum, default_value = "auto")]
    pub renderer: crate::sim::RendererChoice,
    /// Map integration: auto (the CPU twin on a CPU rasteriser such as
    /// llvmpipe, where it is faster; the GPU kernels on a hardware GPU), gpu
    /// or cpu. Both give the same map on llvmpipe.
    #[arg(long = "map-on", value_enum, default_value = "auto")]
    pub map_on: crate::map::MapChoice,
    #[command(flatten)]
    pub scoring: ScoringArgs,
    #[command(flatten)]
    pub surface: SurfaceFilterArgs,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long, default_value = "out/explore")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct NextViewArgs {
    #[command(flatten)]
    pub log: LogArgs,
    /// Up axis of the log's world frame.
    #[arg(long)]
    pub up: Option<UpAxis>,
    /// Sensor range: returns beyond it are dropped, metres.
    #[arg(long, default_value_t = camera::DEFAULT_MAX_DEPTH_M)]
    pub max_depth: f32,
    /// Policy: scage, frontier or nbvp.
    #[arg(long, value_enum, default_value = "scage")]
    pub policy: crate::policy::PolicyKind,
    /// SCAGE utility: g*s/d (paper), g/d, s/d or s.
    #[arg(long, value_enum, default_value = "g*s/d")]
    pub utility: crate::plan::utility::UtilityKind,
    /// The box to explore, xmin,ymin,zmin,xmax,ymax,zmax in metres (world,
    /// +Z up); default: the observed part of the map. Its bottom is the floor.
    #[arg(long, allow_hyphen_values = true)]
    pub explore_box: Option<String>,
    /// Heights views may take, lo,hi in metres (absolute z); default: the
    /// heights the log's camera was at, widened by 0.3 m each way.
    #[arg(long, allow_hyphen_values = true)]
    pub height_band: Option<String>,
    #[command(flatten)]
    pub map: MapConfigArgs,
    #[command(flatten)]
    pub surface: SurfaceFilterArgs,
    /// Policy settings as a suite file's `policy_config` (any subset of the
    /// fields of `scage`, `frontier`, `nbvp`): a JSON file or inline JSON,
    /// e.g. '{"scage": {"views": {"relocate": true}}}'.
    #[arg(long)]
    pub policy_config: Option<String>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Seed of the planner's random choices (RRT*, NBVP's tree).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "out/next_view")]
    pub out: PathBuf,
}

/// Reads `--policy-config`: a JSON file, or inline JSON when it starts
/// with `{` (a suite file's `policy_config`: any subset of the fields of
/// `scage`, `frontier`, `nbvp`; none gives the defaults), with the P̃
/// filter flags applied to SCAGE when given.
fn read_policy_configs(
    arg: Option<&str>,
    surface: &SurfaceFilterArgs,
) -> Result<crate::policy::registry::PolicyConfigs> {
    let mut c: crate::policy::registry::PolicyConfigs = match arg {
        None => Default::default(),
        Some(s) => {
            let (origin, text) = if s.trim_start().starts_with('{') {
                ("--policy-config".to_string(), s.to_string())
            } else {
                let text = std::fs::read_to_string(s).map_err(|e| Error::io(s, e))?;
                (s.to_string(), text)
            };
            serde_json::from_str(&text)
                .map_err(|e| Error::decode(origin, "reading the policy settings", e))?
        }
    };
    c.scage.surface = surface.apply_to(c.scage.surface);
    Ok(c)
}

impl NextViewArgs {
    /// `--policy-config`, with the P̃ filter flags applied to SCAGE when given.
    fn policy_configs(&self) -> Result<crate::policy::registry::PolicyConfigs> {
        read_policy_configs(self.policy_config.as_deref(), &self.surface)
    }

    pub fn job(&self) -> Result<crate::jobs::next_view::NextViewJob> {
        let height_band_m = match &self.height_band {
            None => None,
            Some(s) => {
                let v: Vec<f32> = s
                    .split(',')
                    .map(|x| x.trim().parse::<f32>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| {
                        Error::invalid("--height-band", format!("{s:?}; expected lo,hi"))
                    })?;
                match v.as_slice() {
                    [lo, hi] if lo.is_finite() && hi.is_finite() && lo <= hi => Some((*lo, *hi)),
                    _ => {
                        return Err(Error::invalid(
                            "--height-band",
                            format!("{s:?}; expected lo,hi in metres with lo <= hi"),
                        ));
                    }
                }
            }
        };
        let episode = crate::episode::EpisodeConfig::default();
        Ok(crate::jobs::next_view::NextViewJob {
            log: self.log.job(self.map.config(), &self.out),
            policy: crate::policy::PolicySpec {
                kind: self.policy,
                utility: self.utility,
                lookahead: None,
                noisy: false,
                calibrated: false,
                blend_chunks: false,
                split_clusters: false,
                blind_cones: false,
                blind_keep_scale: false,
                relocate_views: false,
                require_gain: false,
                frontier_fallback: false,
                align_depth: false,
                carve: self.map.sensor_model.carve,
            },
            configs: self.policy_configs()?,
            robot: episode.robot,
            clearance_margin_m: episode.clearance_margin_m,
            explore_box: self.explore_box.as_deref().map(parse_box).transpose()?,
            height_band_m,
            seed: self.seed,
        })
    }
}

#[derive(Args)]
pub struct CalibrateArgs {
    /// Δ-Net weights (.bpk); its .json sidecar is rewritten.
    #[arg(long)]
    pub weights: PathBuf,
    /// Complete training apartments to measure on (seeds from 1 000 000).
    #[arg(long, default_value_t = crate::train::CALIBRATION_SCENES)]
    pub scenes: usize,
    /// Burn backend: auto, flex or wgpu.
    #[arg(long, value_enum, default_value = "auto")]
    pub nn_backend: crate::anomaly::backend::NnBackend,
}

#[derive(Args)]
pub struct TrainArgs {
    /// Model size.
    #[arg(long, value_enum, default_value = "tiny")]
    pub preset: crate::anomaly::delta_net::Preset,
    /// Optimiser steps.
    #[arg(long, default_value_t = 3000)]
    pub steps: u64,
    /// Chunks per step.
    #[arg(long, default_value_t = 4)]
    pub batch: usize,
    /// Peak learning rate (AdamW; linear warmup, cosine decay to 5 %).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Warmup steps.
    #[arg(long, default_value_t = 100)]
    pub warmup: u64,
    /// AdamW weight decay.
    #[arg(long, default_value_t = 1e-4)]
    pub weight_decay: f32,
    /// Seed of the data stream and the initial weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Procedural training apartments (seeds from 1 000 000, disjoint from proc-10).
    #[arg(long, default_value_t = 24)]
    pub scenes: usize,
    /// Folder of extra training meshes (repeatable).
    #[arg(long = "meshes")]
    pub mesh_dirs: Vec<PathBuf>,
    /// Points per chunk.
    #[arg(long, default_value_t = 4096)]
    pub chunk_points: usize,
    /// Training pairs: corrupted (complete surface chunks with synthetic
    /// corruptions: the paper's recipe, assets/delta_net_tiny.bpk), observed
    /// (chunks of partial maps made by the sensor and map pipeline, against
    /// the complete surface; with `--target shift` the embedded default),
    /// or mixed (half each).
    #[arg(long, value_enum, default_value = "corrupted")]
    pub data: crate::train::TrainingSource,
    /// Partial maps per training scene (observed and mixed data).
    #[arg(long, default_value_t = 6)]
    pub maps_per_scene: usize,
    /// Frames per partial map, uniform in MIN,MAX (observed and mixed data;
    /// the evaluation's frontier maps have 30 and 100).
    #[arg(long, value_parser = parse_frame_range, default_value = "1,24")]
    pub map_frames: [usize; 2],
    /// Random walks: metres moved between frames (observed and mixed data).
    #[arg(long, default_value_t = 0.25)]
    pub map_step: f32,
    /// Where a partial map's poses come from: walk (spins and random walks)
    /// or frontier (the frontier policy's episode from the map's start, one
    /// frame per step; needs a GPU context, llvmpipe will do).
    #[arg(long, value_enum, default_value = "walk")]
    pub map_trajectory: crate::train::observed::MapTrajectory,
    /// Draw samples from noisy maps in the proportion the recipe's noise
    /// fraction (0.5) sets, and from clean ones otherwise (without it chunks
    /// are drawn uniformly, and noisy maps, with about three times the
    /// chunks, give 76 % of them).
    #[arg(long)]
    pub balance_noise: bool,
    /// Observed data: keep only target surface within this many metres of
    /// an observed point (0: the whole complete surface in the chunk's radius).
    #[arg(long, default_value_t = 0.0)]
    pub target_margin: f32,
    /// Observed data: surface (the paper's Chamfer to the complete surface),
    /// shift (beyond the paper: per-point shift towards the nearest unseen
    /// ground-truth surface, mean squared error) or unseen-share (shift's
    /// direction, its length the radius × the unseen share of the surface
    /// within the radius).
    #[arg(long, value_enum, default_value = "surface")]
    pub target: crate::train::observed::ObservedTarget,
    /// Shift targets: reach of the shift, metres (shift: |Δ*| = radius −
    /// distance; unseen-share: the ball whose unseen share sets |Δ*|).
    #[arg(long, default_value_t = 0.3)]
    pub shift_radius: f32,
    /// Shift targets, beyond the paper: unseen surface inside the level
    /// camera's blind cones along the map's own trajectory, widened by
    /// this many metres, is not a target (the floor a ground robot never
    /// sees under itself; `scage+blind` leaves the same out at scoring).
    #[arg(long, value_name = "M")]
    pub blind_target_margin: Option<f32>,
    /// Beyond the paper: feed each point's unit direction towards the
    /// sensor that saw it to the network beside its position (observed
    /// data only; complete surface has no sensor).
    #[arg(long)]
    pub view_dir_input: bool,
    /// Shift target, beyond the paper: weigh each point's squared error by
    /// 1 − its depth in the chunk (rank from the centre over the chunk's
    /// size), as `--combine weighted` weighs |Δ| at scoring.
    #[arg(long)]
    pub depth_weighted_loss: bool,
    /// Folder caching the partial maps under a hash of their recipe, so a
    /// rerun or --resume does not regenerate them.
    #[arg(long, default_value = "out/train_cache")]
    pub data_cache: PathBuf,
    /// Write a checkpoint every K steps.
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u64,
    /// Also keep the weights every K steps as `snapshots/step_NNNNNN.bpk`
    /// in --out (loadable with --weights), to choose --steps by validation
    /// results; the training itself is the same.
    #[arg(long)]
    pub snapshot_every: Option<u64>,
    /// Beyond the paper: write as delta_net.bpk the parameter-wise mean of
    /// the last K snapshots (the final step's and the K − 1 before it)
    /// instead of the final weights; needs --snapshot-every dividing --steps.
    #[arg(long)]
    pub average_snapshots: Option<u64>,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// Burn backend for Δ-Net: auto (wgpu on a hardware GPU, else flex), flex or wgpu.
    #[arg(long, value_enum, default_value = "auto")]
    pub nn_backend: crate::anomaly::backend::NnBackend,
    /// Output folder.
    #[arg(long, default_value = "out/train")]
    pub out: PathBuf,
}

#[derive(Args, Clone)]
pub struct MapConfigArgs {
    /// Voxel edge, metres.
    #[arg(long, default_value_t = 0.05)]
    pub voxel: f32,
    /// Refuse to grow the GPU map beyond this many MiB.
    #[arg(long, default_value_t = 2048)]
    pub max_map_mib: u64,
    #[command(flatten)]
    pub sensor_model: SensorModelArgs,
}

/// The map's sensor model, shared by `map`, `explore` and `next-view`.
#[derive(Args, Clone)]
pub struct SensorModelArgs {
    /// The carving sensor model: a miss lowers a voxel's occupancy twice as
    /// much as a hit raises it (hit 0.6, miss 0.3 against OctoMap's 0.7,
    /// 0.4), so the band that depth noise puts in front of surfaces is
    /// carved away. For depth estimates and other noisy depth such as
    /// --noise (beyond the paper; label suffix +carve).
    #[arg(long)]
    pub carve: bool,
}

impl MapConfigArgs {
    pub fn config(&self) -> crate::map::MapConfig {
        let map = crate::map::MapConfig {
            voxel_size_m: self.voxel,
            max_gpu_bytes: self.max_map_mib << 20,
            ..Default::default()
        };
        if self.sensor_model.carve {
            map.carving()
        } else {
            map
        }
    }
}

#[derive(Args)]
pub struct MapArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Camera pose x,y,z[,yaw_deg[,pitch_deg]]; repeat. Default: --spin views at each start pose.
    #[arg(long = "pose", allow_hyphen_values = true)]
    pub poses: Vec<String>,
    /// Yaw steps per start pose when no --pose is given.
    #[arg(long, default_value_t = 8)]
    pub spin: usize,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub map: MapConfigArgs,
    /// Apply the noisy-depth model.
    #[arg(long)]
    pub noise: bool,
    /// Seed of the depth noise and of the GT surface sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub log: LogArgs,
    /// With --frames: keep watching the log for frames another process
    /// appends, integrating them and rewriting the outputs atomically.
    #[arg(long, requires = "frames")]
    pub follow: bool,
    /// With --follow: seconds between looks at the log.
    #[arg(long, default_value_t = 0.5, requires = "follow")]
    pub poll_s: f64,
    /// With --follow: stop after this many seconds without a new frame
    /// (default: run until interrupted).
    #[arg(long, requires = "follow")]
    pub idle_s: Option<f64>,
    /// Output folder.
    #[arg(long, default_value = "out/map")]
    pub out: PathBuf,
}

/// A real sensor log instead of a scene (`logs`): its folder and how to read it.
/// `--up` names the log's up axis (default z), `--max-depth` the range kept.
#[derive(Args, Clone)]
pub struct LogArgs {
    /// Map this sensor log (a TUM RGB-D or Redwood folder, .pcd/.ply point
    /// clouds, or a ROS 2 bag in MCAP) instead of rendering a scene.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Layout of --frames (default: detected from its files).
    #[arg(long, value_enum, requires = "frames")]
    pub format: Option<crate::logs::LogFormat>,
    /// Depth units per metre in the PNGs (default: TUM 5000, Redwood 1000).
    #[arg(long, requires = "frames")]
    pub depth_scale: Option<f32>,
    /// Intrinsics fx,fy,cx,cy in pixels, OpenCV convention (pixel centres at
    /// integers); default: the log's camera*.json or TUM's calibration.
    #[arg(long, requires = "frames")]
    pub intrinsics: Option<String>,
    /// Camera axes of the log's poses.
    #[arg(long, value_enum, default_value = "optical")]
    pub camera_convention: crate::logs::CameraConvention,
    /// TUM: trajectory file (default: groundtruth.txt in the folder).
    #[arg(long, requires = "frames")]
    pub trajectory: Option<PathBuf>,
    /// Point clouds: the sensor position x,y,z in the log's world frame
    /// (default: each PCD's VIEWPOINT; PLY clouds need it).
    #[arg(long, allow_hyphen_values = true, requires = "frames")]
    pub sensor_origin: Option<String>,
    /// ROS 2 bags: the depth topic (sensor_msgs/msg/Image, 16UC1 or 32FC1;
    /// default: the bag's only Image topic).
    #[arg(long, requires = "frames")]
    pub depth_topic: Option<String>,
    /// ROS 2 bags: the CameraInfo topic (default: camera_info beside the depth topic).
    #[arg(long, requires = "frames")]
    pub camera_info_topic: Option<String>,
    /// ROS 2 bags: a geometry_msgs/msg/PoseStamped topic of the camera's
    /// optical-frame pose (default: the /tf tree).
    #[arg(long, requires = "frames")]
    pub pose_topic: Option<String>,
    /// ROS 2 bags: the /tf frame that is the world (poses are world → the
    /// image's frame_id).
    #[arg(long, default_value = "map")]
    pub tf_world_frame: String,
    /// TUM and bags: largest time difference between a depth frame and its pose, seconds.
    #[arg(long, default_value_t = 0.02)]
    pub max_time_diff: f64,
    /// Integrate every N-th frame.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub stride: u64,
    /// Integrate at most this many frames.
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// Scale each depth frame onto the map before integrating it (the
    /// median ratio of the map's P̃ to the frame where both see the same
    /// surface, half of it applied): for monocular depth estimates, whose
    /// frame-wide scale is off. The factors are in metrics.json.
    #[arg(long, requires = "frames")]
    pub align_depth: bool,
}

impl LogArgs {
    /// Opens `--frames` (`None` when not given); `up` and `max_depth_m` come
    /// from the command's scene and camera flags.
    pub fn open(
        &self,
        up: Option<UpAxis>,
        max_depth_m: f32,
    ) -> Result<Option<Box<dyn crate::logs::FrameSource>>> {
        let Some(dir) = &self.frames else {
            return Ok(None);
        };
        let opts = self.options(up, max_depth_m)?;
        crate::logs::open(dir, self.format, &opts).map(Some)
    }

    /// How the log is read (`--frames` aside).
    pub fn options(&self, up: Option<UpAxis>, max_depth_m: f32) -> Result<crate::logs::LogOptions> {
        Ok(crate::logs::LogOptions {
            depth_units_per_m: self.depth_scale,
            max_depth_m,
            pinhole: self
                .intrinsics
                .as_deref()
                .map(crate::logs::intrinsics::Pinhole::parse)
                .transpose()?,
            world_from_log: up.unwrap_or(UpAxis::Z).world_from_file(),
            convention: self.camera_convention,
            max_time_diff_s: self.max_time_diff,
            trajectory: self.trajectory.clone(),
            sensor_origin: self.sensor_origin.as_deref().map(parse_point).transpose()?,
            depth_topic: self.depth_topic.clone(),
            camera_info_topic: self.camera_info_topic.clone(),
            pose_topic: self.pose_topic.clone(),
            tf_world_frame: self.tf_world_frame.clone(),
        })
    }

    pub fn job(
        &self,
        map: crate::map::MapConfig,
        out: &std::path::Path,
    ) -> crate::jobs::log_map::LogMapJob {
        crate::jobs::log_map::LogMapJob {
            map,
            stride: self.stride as usize,
            max_frames: self.max_frames,
            out_dir: out.to_path_buf(),
            depth_align: self
                .align_depth
                .then(crate::map::depth_align::DepthAlignConfig::default),
        }
    }
}

#[derive(Args, Clone)]
pub struct SceneArgs {
    /// Scene: mesh file, proc:NAME or proc:seed=N.
    #[arg(long, default_value = "proc:default")]
    pub scene: String,
    /// Up axis of a mesh file (default: y for glTF, z for PLY/OBJ).
    #[arg(long)]
    pub up: Option<UpAxis>,
    /// Factor from file units to metres (e.g. 0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
    /// Ground-truth free space, which coverage counts: `flood` fills from
    /// the starts; `under-roof` keeps the flood under the mesh, for a room
    /// cut open at a side (the Van Gogh room); its GT surface (Chamfer, the
    /// prior's labels) is what a line of sight from that free space reaches.
    #[arg(long, value_enum, default_value_t = FreeSpaceRule::Flood)]
    pub free_space: FreeSpaceRule,
}

impl SceneArgs {
    pub fn load(&self) -> Result<Scene> {
        let mut scene = Scene::load(
            &self.scene,
            &LoadOptions {
                up: self.up,
                scale: self.scale,
            },
        )?;
        scene.free_space = self.free_space;
        Ok(scene)
    }
}

#[derive(Subcommand)]
pub enum SceneCommand {
    /// List the named procedural scenes (default, tiny and the proc-10 suite).
    List,
    /// Print a scene's size, bounds, start poses and rooms as JSON.
    Info(SceneArgs),
    /// Generate a random apartment and write it as .ply or .glb.
    Generate {
        /// Seed of the apartment.
        #[arg(long)]
        seed: u64,
        /// Number of rooms (default: drawn from the seed).
        #[arg(long)]
        rooms: Option<usize>,
        /// Interior size WxL in metres, e.g. 9x7 (default: drawn from the seed).
        #[arg(long)]
        size: Option<String>,
        /// Output file (.ply or .glb).
        #[arg(long)]
        out: PathBuf,
    },
    /// Sample valid start poses for a mesh (free at 1.2 m, 0.6 m from every
    /// surface, inside the building, in a free region of at least 4 m²) and
    /// print them as JSON, or write a suite file with --out.
    Starts {
        #[command(flatten)]
        scene: SceneArgs,
        /// Number of start poses.
        #[arg(short = 'n', long, default_value_t = 3)]
        n: usize,
        /// Seed of the sampler.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Count the scene's explorable bounds as walls, for a mesh open to
        /// the outside (a cut-away room, a partial scan): a ray leaving them
        /// counts as a hit, and a start keeps its clearance from them.
        #[arg(long)]
        bounds_are_walls: bool,
        /// Write a one-scene suite file (.json) with these starts.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write a scene's mesh as .ply or .glb.
    Export {
        #[command(flatten)]
        scene: SceneArgs,
        /// Output file (.ply or .glb).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args, Clone)]
pub struct CameraArgs {
    /// Image width, pixels.
    #[arg(long, default_value_t = camera::DEFAULT_WIDTH)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = camera::DEFAULT_HEIGHT)]
    pub height: u32,
    /// Horizontal field of view, degrees (square pixels).
    #[arg(long, default_value_t = camera::DEFAULT_FOV_DEG)]
    pub fov_deg: f32,
    /// Sensor range (largest z-depth reported), metres.
    #[arg(long, default_value_t = camera::DEFAULT_MAX_DEPTH_M)]
    pub max_depth: f32,
}

impl CameraArgs {
    pub fn intrinsics(&self) -> Result<Intrinsics> {
        if !(self.fov_deg > 1.0 && self.fov_deg < 179.0) {
            return Err(Error::invalid(
                "--fov-deg",
                format!("{}; expected 1..179 degrees", self.fov_deg),
            ));
        }
        let k = Intrinsics::from_fov(
            self.width,
            self.height,
            self.fov_deg.to_radians(),
            self.max_depth,
        );
        k.validate()?;
        Ok(k)
    }
}

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Camera pose x,y,z[,yaw_deg[,pitch_deg]] (metres, degrees; yaw 0 looks along +X).
    /// Repeat for several frames. Default: the scene's start poses.
    #[arg(long = "pose", allow_hyphen_values = true)]
    pub poses: Vec<String>,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Apply the noisy-depth model (monocular-estimate stand-in).
    #[arg(long)]
    pub noise: bool,
    /// Seed of the depth noise.
    #[arg(long, default_value_t = 0)]
    pub noise_seed: u64,
    /// Render with the GPU kernels or their CPU twins.
    #[arg(long, value_enum, default_value = "gpu")]
    pub device: crate::jobs::RenderDevice,
    /// Output folder.
    #[arg(long, default_value = "out/render")]
    pub out: PathBuf,
}

#[derive(Subcommand)]
pub enum ProfileCommand {
    /// Depth rendering rays/s: GPU kernel vs CPU twin on the same scene and poses.
    Render {
        #[command(flatten)]
        scene: SceneArgs,
        #[command(flatten)]
        camera: CameraArgs,
        /// Poses per batch (yaw steps around the start poses) when no --pose is given.
        #[arg(long, default_value_t = 8)]
        poses: usize,
        /// Camera pose x,y,z[,yaw_deg[,pitch_deg]]; repeat (e.g. a peer benchmark's poses).
        #[arg(long = "pose", allow_hyphen_values = true)]
        pose: Vec<String>,
        /// Timed GPU batches (after one warm-up).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// Map integration rays/s and information-gain rays/s: GPU kernels vs CPU twins.
    Map {
        #[command(flatten)]
        scene: SceneArgs,
        #[command(flatten)]
        camera: CameraArgs,
        /// Depth frames integrated (yaw steps around the start poses) when no --pose is given.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Camera pose x,y,z[,yaw_deg[,pitch_deg]] of a frame; repeat.
        #[arg(long = "pose", allow_hyphen_values = true)]
        pose: Vec<String>,
        /// Candidate poses for information gain.
        #[arg(long, default_value_t = 100)]
        candidates: usize,
        /// Rays per candidate: a GRID x GRID grid.
        #[arg(long, default_value_t = 64)]
        grid: u32,
        /// Timed integrations of all frames into an empty map (after one
        /// warm-up); the median is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Δ-Net inference chunks/s and training steps/s per preset and Burn backend,
    /// each backend's output checked against flex on the same input.
    DeltaNet {
        /// Presets, comma separated (tiny, small, base).
        #[arg(long, value_delimiter = ',', default_value = "tiny,base")]
        presets: Vec<crate::anomaly::delta_net::Preset>,
        /// Backends, comma separated (flex, wgpu).
        #[arg(long, value_delimiter = ',', default_value = "flex,wgpu")]
        backends: Vec<crate::anomaly::backend::NnBackend>,
        #[arg(long, default_value_t = 4096)]
        chunk_points: usize,
        /// Chunks per call.
        #[arg(long, default_value_t = 4)]
        batch: usize,
        /// Timed calls (after one warm-up).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Skip the training-step measurement.
        #[arg(long)]
        no_train: bool,
    },
}

impl ModelArgs {
    /// Loads the Δ-Net these flags name, onto the backend they pick.
    pub fn load(
        &self,
        ctx: Option<&crate::gpu::GpuContext>,
    ) -> Result<crate::policy::registry::LoadedModel> {
        let m = crate::policy::registry::LoadedModel::load(
            self.weights.as_deref(),
            self.nn_backend,
            ctx,
        )?
        .with_ensemble_files(&self.ensemble_weights)?;
        match m.networks() {
            1 => eprintln!("scage: Δ-Net on {}", m.device.description),
            n => eprintln!(
                "scage: Δ-Net ensemble of {n} networks on {}",
                m.device.description
            ),
        }
        Ok(m)
    }
}

impl RenderArgs {
    pub fn job(&self) -> Result<crate::jobs::RenderJob> {
        Ok(crate::jobs::RenderJob {
            poses: parse_poses(&self.poses)?,
            intrinsics: self.camera.intrinsics()?,
            noise: self
                .noise
                .then_some((crate::sim::noise::DepthNoise::default(), self.noise_seed)),
            device: self.device,
            out_dir: self.out.clone(),
        })
    }
}

impl MapArgs {
    pub fn job(&self) -> Result<crate::jobs::MapJob> {
        Ok(crate::jobs::MapJob {
            poses: parse_poses(&self.poses)?,
            spin: self.spin,
            intrinsics: self.camera.intrinsics()?,
            map: self.map.config(),
            noise: self
                .noise
                .then_some((crate::sim::noise::DepthNoise::default(), self.seed)),
            out_dir: self.out.clone(),
            seed: self.seed,
        })
    }
}

impl AnomalyArgs {
    pub fn job(&self) -> Result<crate::jobs::anomalies::AnomalyJob> {
        Ok(crate::jobs::anomalies::AnomalyJob {
            poses: parse_poses(&self.poses)?,
            spin: self.spin,
            intrinsics: self.camera.intrinsics()?,
            map: crate::map::MapConfig::default(),
            score: self.scoring.config(),
            surface: self.surface.filter(),
            out_dir: self.out.clone(),
            evaluate: self.evaluate,
            pca_level: self.pca_level,
            noise: self
                .noise
                .then_some((crate::sim::noise::DepthNoise::default(), self.seed)),
            seed: self.seed,
        })
    }
}

/// Parses `MIN,MAX` for `--map-frames`: two counts with 1 <= MIN <= MAX.
fn parse_frame_range(s: &str) -> std::result::Result<[usize; 2], String> {
    let bad = || format!("{s:?}: expected MIN,MAX frames with 1 <= MIN <= MAX, e.g. 1,24");
    match s.split_once(',') {
        Some((a, b)) => match (a.trim().parse::<usize>(), b.trim().parse::<usize>()) {
            (Ok(a), Ok(b)) if 1 <= a && a <= b => Ok([a, b]),
            _ => Err(bad()),
        },
        None => Err(bad()),
    }
}

/// Parses `x,y,z` (metres) for `--sensor-origin`.
fn parse_point(s: &str) -> Result<glam::Vec3> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::invalid("--sensor-origin", format!("{s:?}; expected x,y,z")))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(glam::Vec3::new(*x, *y, *z)),
        _ => Err(Error::invalid(
            "--sensor-origin",
            format!("{s:?}; expected three finite numbers x,y,z in metres"),
        )),
    }
}

/// Parses `xmin,ymin,zmin,xmax,ymax,zmax` (metres) into a box.
pub fn parse_box(s: &str) -> Result<crate::geom::Aabb> {
    let bad = || {
        Error::invalid(
            "--explore-box",
            format!("{s:?}; expected xmin,ymin,zmin,xmax,ymax,zmax in metres with min < max"),
        )
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>().map_err(|_| bad()))
        .collect::<Result<_>>()?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    let b = crate::geom::Aabb::new(
        glam::Vec3::new(v[0], v[1], v[2]),
        glam::Vec3::new(v[3], v[4], v[5]),
    );
    if b.min.cmpge(b.max).any() {
        return Err(bad());
    }
    Ok(b)
}

/// Parses `x,y,z[,yaw_deg]` (metres, degrees) into a level pose.
pub fn parse_start_pose(s: &str) -> Result<crate::sensor::camera::Pose> {
    let bad = || {
        Error::invalid(
            "--start-pose",
            format!("{s:?}; expected x,y,z[,yaw_deg] in metres/degrees, e.g. 1.5,2,1.2,90"),
        )
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>().map_err(|_| bad()))
        .collect::<Result<_>>()?;
    if !(3..=4).contains(&v.len()) || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    Ok(crate::sensor::camera::Pose::new(
        glam::Vec3::new(v[0], v[1], v[2]),
        v.get(3).copied().unwrap_or(0.0).to_radians(),
        0.0,
    ))
}

impl ExploreArgs {
    pub fn spec(&self) -> crate::policy::PolicySpec {
        crate::policy::PolicySpec {
            kind: self.policy,
            utility: self.utility,
            lookahead: self.lookahead,
            noisy: self.noise,
            calibrated: self.scoring.normalisation
                == Some(crate::anomaly::chunks::Normalisation::Calibrated),
            blend_chunks: self.scoring.combine == Some(crate::anomaly::chunks::Combine::Weighted),
            split_clusters: self.split_clusters,
            blind_cones: self.blind_cones || self.blind_keep_scale,
            blind_keep_scale: self.blind_keep_scale,
            relocate_views: self.relocate_views,
            require_gain: self.require_gain,
            frontier_fallback: self.frontier_fallback,
            align_depth: self.align_depth,
            carve: self.sensor_model.carve,
        }
    }

    /// `--start-pose`, parsed.
    pub fn start_pose(&self) -> Result<Option<crate::sensor::camera::Pose>> {
        self.start_pose.as_deref().map(parse_start_pose).transpose()
    }

    pub fn episode_config(&self) -> Result<crate::episode::EpisodeConfig> {
        if self.steps == Some(0) {
            return Err(Error::invalid("--steps", "0; expected at least 1 frame"));
        }
        Ok(crate::episode::EpisodeConfig {
            step_budget: self.steps,
            seed: self.seed,
            noise: self.noise.then(crate::sim::noise::DepthNoise::default),
            depth_align: self
                .align_depth
                .then(|| crate::map::depth_align::DepthAlignConfig {
                    tiles: self.align_tiles,
                    strength: self.align_strength,
                    max_rel_error: self.align_gate,
                    ..Default::default()
                }),
            intrinsics: self.camera.intrinsics()?,
            dump_dir: self.dump_anomalies.then(|| self.out.join("anomalies")),
            explore_box: self.explore_box.as_deref().map(parse_box).transpose()?,
            chamfer_every: self.chamfer_every,
            renderer: self.renderer,
            map_choice: self.map_on,
            policies: self.policy_configs()?,
            ..Default::default()
        })
    }

    /// `--policy-config`, with the scoring flags on top field by field and
    /// the P̃ filter flags when given (without the file, the flags are the
    /// settings).
    fn policy_configs(&self) -> Result<crate::policy::registry::PolicyConfigs> {
        let mut c = read_policy_configs(self.policy_config.as_deref(), &self.surface)?;
        c.scage.score = self.scoring.apply_to(c.scage.score);
        Ok(c)
    }
}

impl TrainArgs {
    pub fn config(&self) -> crate::train::TrainConfig {
        crate::train::TrainConfig {
            model: crate::anomaly::delta_net::DeltaNetConfig::preset(self.preset)
                .with_view_dir_input(self.view_dir_input),
            data: crate::train::data::DataConfig {
                chunk_points: self.chunk_points,
                ..Default::default()
            },
            scenes: self.scenes,
            mesh_dirs: self.mesh_dirs.clone(),
            steps: self.steps,
            batch: self.batch,
            learning_rate: self.lr,
            warmup_steps: self.warmup,
            weight_decay: self.weight_decay,
            seed: self.seed,
            checkpoint_every: self.checkpoint_every,
            snapshot_every: self.snapshot_every,
            average_snapshots: self.average_snapshots,
            recipe: std::env::args().collect::<Vec<_>>().join(" "),
            source: self.data,
            observation: crate::train::observed::ObservationRecipe {
                maps_per_scene: self.maps_per_scene,
                frames: self.map_frames,
                step_m: self.map_step,
                trajectory: self.map_trajectory,
                balance_noise: self.balance_noise,
                target_margin_m: self.target_margin,
                target: self.target,
                shift_radius_m: self.shift_radius,
                depth_weighted_loss: self.depth_weighted_loss,
                blind_target_margin_m: self.blind_target_margin,
                ..Default::default()
            },
            observation_cache: Some(self.data_cache.clone()),
        }
    }
}

impl BenchRunArgs {
    pub fn request(&self) -> crate::jobs::bench::BenchRequest {
        crate::jobs::bench::BenchRequest {
            suite: self.suite.clone(),
            policies: self.policies.clone(),
            ablations: self.ablations,
            starts: self.starts,
            runs: self.runs,
            steps: self.steps,
            shard: self.shard.clone(),
            out: self.out.clone(),
            mixed_versions: self.mixed_versions,
        }
    }
}

/// The `--pose` values, parsed.
pub fn parse_poses(poses: &[String]) -> Result<Vec<crate::sensor::camera::Pose>> {
    poses
        .iter()
        .map(|p| crate::sensor::camera::Pose::parse(p))
        .collect()
}

/// Profiling poses: the `--pose` values, or `n` yaw steps around the start poses.
pub fn profile_matrices(scene: &Scene, pose: &[String], n: usize) -> Result<Vec<glam::Mat4>> {
    if pose.is_empty() {
        return Ok(crate::jobs::profile_poses(scene, n.max(1)));
    }
    Ok(parse_poses(pose)?
        .iter()
        .map(|p| p.world_from_camera())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `scage SUBCOMMAND EXTRA…`, parsed.
    fn command(subcommand: &str, extra: &[&str]) -> std::result::Result<Command, clap::Error> {
        let argv = ["scage", subcommand]
            .into_iter()
            .chain(extra.iter().copied());
        Ok(Cli::try_parse_from(argv)?.command)
    }

    fn train_args(extra: &[&str]) -> std::result::Result<TrainArgs, clap::Error> {
        match command("train", extra)? {
            Command::Train(t) => Ok(t),
            _ => unreachable!("parsed `train`"),
        }
    }

    fn explore_args(extra: &[&str]) -> std::result::Result<ExploreArgs, clap::Error> {
        match command("explore", extra)? {
            Command::Explore(e) => Ok(e),
            _ => unreachable!("parsed `explore`"),
        }
    }

    #[test]
    fn explore_policy_config_reaches_the_episode_and_flags_apply_on_top() {
        let policies = |extra: &[&str]| {
            explore_args(extra)
                .unwrap()
                .episode_config()
                .unwrap()
                .policies
        };
        let defaults = policies(&[]);
        assert!(!defaults.scage.views.relocate);
        let inline =
            r#"{"scage": {"views": {"relocate": true}, "score": {"combine": "weighted"}}}"#;
        let c = policies(&["--policy-config", inline]);
        assert!(c.scage.views.relocate);
        assert_eq!(
            c.scage.score.combine,
            crate::anomaly::chunks::Combine::Weighted
        );
        // A scoring flag given wins over the file's field; the others stay.
        let c = policies(&["--policy-config", inline, "--chunking", "tiled"]);
        assert!(c.scage.views.relocate);
        assert_eq!(
            c.scage.score.chunking,
            crate::anomaly::chunks::Chunking::Tiled
        );
        assert_eq!(
            c.scage.score.combine,
            crate::anomaly::chunks::Combine::Weighted
        );
        // Typed out at its default value, a flag still wins over the file.
        let c = policies(&["--policy-config", inline, "--combine", "max"]);
        assert_eq!(c.scage.score.combine, crate::anomaly::chunks::Combine::Max);
        // The episode's label names what the settings switch on.
        let label = |extra: &[&str]| {
            let args = explore_args(extra).unwrap();
            let c = args.episode_config().unwrap().policies;
            crate::policy::registry::effective_label(&args.spec(), &c)
        };
        assert_eq!(label(&["--policy-config", inline]), "scage+blend+relocate");
        assert_eq!(
            label(&["--policy-config", inline, "--combine", "max", "--noise"]),
            "scage+relocate*"
        );
        assert_eq!(label(&[]), "scage");
        // The P̃ filter flags apply field by field too.
        let filtered = r#"{"scage": {"surface": {"min_returns": 3}}}"#;
        let c = policies(&["--policy-config", filtered]);
        assert_eq!(
            (c.scage.surface.occupied_only, c.scage.surface.min_returns),
            (false, 3)
        );
        let c = policies(&["--policy-config", filtered, "--occupied-only"]);
        assert_eq!(
            (c.scage.surface.occupied_only, c.scage.surface.min_returns),
            (true, 3)
        );
        let c = policies(&["--policy-config", filtered, "--min-returns", "0"]);
        assert_eq!(c.scage.surface.min_returns, 0);
        let typo = r#"{"scage": {"views": {"relocat": true}}}"#;
        let Err(bad) = explore_args(&["--policy-config", typo])
            .unwrap()
            .episode_config()
        else {
            panic!("an unknown field is refused");
        };
        let bad = bad.to_string();
        assert!(
            bad.contains("--policy-config") && bad.contains("relocat"),
            "{bad}"
        );
    }

    #[test]
    fn carve_means_the_carving_sensor_model_in_explore_map_and_next_view() {
        assert!(!explore_args(&[]).unwrap().spec().carve);
        assert!(explore_args(&["--carve"]).unwrap().spec().carve);
        let carving = crate::map::MapConfig::default().carving();
        for sub in ["map", "next-view"] {
            let config = |extra: &[&str]| match command(sub, extra).unwrap() {
                Command::Map(m) => m.map.config(),
                Command::NextView(n) => n.map.config(),
                _ => unreachable!("parsed `{sub}`"),
            };
            assert_eq!(config(&[]), crate::map::MapConfig::default(), "{sub}");
            assert_eq!(config(&["--carve"]), carving, "{sub}");
        }
    }

    #[test]
    fn blind_keep_scale_runs_scage_blindmask() {
        let spec = |extra: &[&str]| explore_args(extra).unwrap().spec().label();
        assert_eq!(spec(&["--blind-cones"]), "scage+blind");
        assert_eq!(spec(&["--blind-keep-scale"]), "scage+blindmask");
        assert_eq!(
            spec(&["--blind-cones", "--blind-keep-scale"]),
            "scage+blindmask"
        );
        assert_eq!(
            spec(&["--split-clusters", "--blind-cones", "--frontier-fallback"]),
            "scage+split+blind+frontier"
        );
    }

    #[test]
    fn map_flags_reach_the_observation_recipe() {
        let defaults = train_args(&[]).unwrap().config().observation;
        assert_eq!(defaults.frames, [1, 24]);
        assert_eq!(defaults.step_m, 0.25);
        assert!(!defaults.balance_noise);
        assert_eq!(defaults.blind_target_margin_m, None);
        assert_eq!(
            defaults.trajectory,
            crate::train::observed::MapTrajectory::Walk
        );
        let r = train_args(&[
            "--map-frames",
            "30,100",
            "--map-step",
            "0.5",
            "--map-trajectory",
            "frontier",
            "--balance-noise",
            "--blind-target-margin",
            "0.3",
        ])
        .unwrap()
        .config()
        .observation;
        assert_eq!(r.frames, [30, 100]);
        assert_eq!(r.step_m, 0.5);
        assert_eq!(
            r.trajectory,
            crate::train::observed::MapTrajectory::Frontier
        );
        assert!(r.balance_noise);
        assert_eq!(r.blind_target_margin_m, Some(0.3));
        for bad in ["0,10", "10,5", "7", "a,b"] {
            let e = train_args(&["--map-frames", bad])
                .err()
                .expect(bad)
                .to_string();
            assert!(
                e.contains("--map-frames") && e.contains("MIN,MAX"),
                "{bad}: {e}"
            );
        }
    }
}
