//! `scage` command line: parses flags, calls the library, prints one-line errors.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use scage::gpu::{GpuContext, GpuOptions, context};
use scage::jobs;
use scage::scene::Scene;
use scage::scene::load::{LoadOptions, UpAxis};
use scage::scene::procedural::ApartmentSpec;
use scage::sensor::camera::{self, Intrinsics, Pose};
use scage::sensor::noise::DepthNoise;
use scage::{Error, Result};

/// SCAGE: scene-anomaly guided exploration with a GPU depth/mapping pipeline.
///
/// Scenes are named as a mesh file (.glb/.gltf/.ply/.obj), `proc:NAME` for a
/// named procedural scene (see `scage scene list`) or `proc:seed=N`.
/// World frame: +Z up, metres.
#[derive(Parser)]
#[command(name = "scage", version, about, long_about)]
struct Cli {
    /// GPU adapter to use: case-insensitive substring of its name (see `scage adapters`).
    #[arg(long, global = true, env = context::ADAPTER_ENV)]
    adapter: Option<String>,
    /// GPU backends to consider: vulkan, gl, metal, dx12 or all (comma separated).
    #[arg(long, global = true, env = context::BACKEND_ENV)]
    backend: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
    /// Score a partial map of a scene with Δ-Net: anomaly PLY, per-view anomaly images,
    /// encoder-feature PCA, and optionally AUROC against unobserved GT surface.
    Anomalies(AnomalyArgs),
    /// Run one exploration episode (SCAGE or a baseline) and write its metrics and images.
    Explore(ExploreArgs),
    /// Measure throughput, GPU kernels beside their CPU twins.
    #[command(subcommand)]
    Profile(ProfileCommand),
    /// Benchmark policies over a suite (scenes × start poses × runs); resumable,
    /// shardable; writes report.md/csv/json. `bench merge` / `bench report` below.
    Bench(BenchArgs),
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct BenchArgs {
    #[command(subcommand)]
    command: Option<BenchCommand>,
    #[command(flatten)]
    run: BenchRunArgs,
}

#[derive(Subcommand)]
enum BenchCommand {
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
}

#[derive(Args)]
struct BenchRunArgs {
    /// proc-10, a suite .json file (scenes, start poses, budgets) or a folder of meshes.
    #[arg(long, default_value = "proc-10")]
    suite: String,
    /// Comma-separated policies: scage, frontier, nbvp, scage[s], scage[s/d], scage[g/d],
    /// scage+lookahead; a trailing * runs it on noisy depth (e.g. scage*).
    #[arg(long, default_value = "scage,frontier,nbvp")]
    policies: String,
    /// Also run the utility ablations (scage[s], scage[s/d], scage[g/d], scage+lookahead).
    #[arg(long)]
    ablations: bool,
    /// Start poses per scene (the first K of each scene's list).
    #[arg(long, default_value_t = 3)]
    starts: usize,
    /// Runs (seeds) per scene, policy and start.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Frames per episode (default: each scene's step budget).
    #[arg(long)]
    steps: Option<u32>,
    /// Run every N-th episode, offset i: `i/N` (default from SLURM_ARRAY_TASK_ID/COUNT).
    #[arg(long)]
    shard: Option<String>,
    #[command(flatten)]
    model: ModelArgs,
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
}

#[derive(Args, Clone)]
struct ModelArgs {
    /// Δ-Net weights (.bpk with its .json sidecar); default: the embedded shipped weights.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Burn backend for Δ-Net: auto (wgpu on a hardware GPU, else flex), flex or wgpu.
    #[arg(long, value_enum, default_value = "auto")]
    nn_backend: scage::anomaly::backend::Backend,
}

impl ModelArgs {
    fn load(&self, ctx: Option<&GpuContext>) -> Result<jobs::explore::LoadedModel> {
        let device = scage::anomaly::backend::choose_device(ctx, self.nn_backend)?;
        eprintln!("scage: Δ-Net on {}", device.description);
        let (model, meta) = match &self.weights {
            Some(p) => scage::anomaly::weights::load(p, &device.device)?,
            None => scage::anomaly::default_weights::load(&device.device)?,
        };
        Ok(jobs::explore::LoadedModel {
            model,
            meta,
            device,
        })
    }
}

#[derive(Args)]
struct AnomalyArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Views building the partial map, x,y,z[,yaw_deg[,pitch_deg]]; default: --spin views at start pose 0.
    #[arg(long = "pose", allow_hyphen_values = true)]
    poses: Vec<String>,
    /// Views over half a turn when no --pose is given.
    #[arg(long, default_value_t = 4)]
    spin: usize,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Compute AUROC of the scores (and baselines) at finding unobserved GT surface.
    #[arg(long)]
    evaluate: bool,
    /// Encoder level for the PCA feature dump (0 = finest); omit to skip.
    #[arg(long)]
    pca_level: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value = "out/anomalies")]
    out: PathBuf,
}

#[derive(Args)]
struct ExploreArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Policy: scage, frontier or nbvp.
    #[arg(long, value_enum, default_value = "scage")]
    policy: scage::policy::PolicyKind,
    /// SCAGE utility: g*s/d (paper), g/d, s/d or s.
    #[arg(long, value_enum, default_value = "g*s/d")]
    utility: scage::plan::utility::UtilityKind,
    /// SCAGE two-step lookahead with discount γ.
    #[arg(long)]
    lookahead: Option<f64>,
    /// Index of the scene's start pose.
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Seed of the episode (planning, noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frames to capture (default: the scene's step budget).
    #[arg(long)]
    steps: Option<u32>,
    /// Noisy depth (monocular-estimate model), the paper's SCAGE* variant.
    #[arg(long)]
    noise: bool,
    /// Write the scored P̃ of every SCAGE iteration to anomalies/.
    #[arg(long)]
    dump_anomalies: bool,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    model: ModelArgs,
    #[arg(long, default_value = "out/explore")]
    out: PathBuf,
}

#[derive(Args)]
struct TrainArgs {
    /// Model size.
    #[arg(long, value_enum, default_value = "tiny")]
    preset: scage::anomaly::delta_net::Preset,
    /// Optimiser steps.
    #[arg(long, default_value_t = 3000)]
    steps: u64,
    /// Chunks per step.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Peak learning rate (AdamW; linear warmup, cosine decay to 5 %).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Warmup steps.
    #[arg(long, default_value_t = 100)]
    warmup: u64,
    /// AdamW weight decay.
    #[arg(long, default_value_t = 1e-4)]
    weight_decay: f32,
    /// Seed of the data stream and the initial weights.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Procedural training apartments (seeds from 1 000 000, disjoint from proc-10).
    #[arg(long, default_value_t = 24)]
    scenes: usize,
    /// Folder of extra training meshes (repeatable).
    #[arg(long = "meshes")]
    mesh_dirs: Vec<PathBuf>,
    /// Points per chunk.
    #[arg(long, default_value_t = 4096)]
    chunk_points: usize,
    /// Write a checkpoint every K steps.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: u64,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    resume: bool,
    /// Burn backend for Δ-Net: auto (wgpu on a hardware GPU, else flex), flex or wgpu.
    #[arg(long, value_enum, default_value = "auto")]
    nn_backend: scage::anomaly::backend::Backend,
    /// Output folder.
    #[arg(long, default_value = "out/train")]
    out: PathBuf,
}

#[derive(Args, Clone)]
struct MapConfigArgs {
    /// Voxel edge, metres.
    #[arg(long, default_value_t = 0.05)]
    voxel: f32,
    /// Refuse to grow the GPU map beyond this many MiB.
    #[arg(long, default_value_t = 2048)]
    max_map_mib: u64,
}

impl MapConfigArgs {
    fn config(&self) -> scage::map::MapConfig {
        scage::map::MapConfig {
            voxel_size_m: self.voxel,
            max_gpu_bytes: self.max_map_mib << 20,
            ..Default::default()
        }
    }
}

#[derive(Args)]
struct MapArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Camera pose x,y,z[,yaw_deg[,pitch_deg]]; repeat. Default: --spin views at each start pose.
    #[arg(long = "pose", allow_hyphen_values = true)]
    poses: Vec<String>,
    /// Yaw steps per start pose when no --pose is given.
    #[arg(long, default_value_t = 8)]
    spin: usize,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    map: MapConfigArgs,
    /// Apply the noisy-depth model.
    #[arg(long)]
    noise: bool,
    /// Seed of the depth noise and of the GT surface sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "out/map")]
    out: PathBuf,
}

#[derive(Args, Clone)]
struct SceneArgs {
    /// Scene: mesh file, proc:NAME or proc:seed=N.
    #[arg(long, default_value = "proc:default")]
    scene: String,
    /// Up axis of a mesh file (default: y for glTF, z for PLY/OBJ).
    #[arg(long)]
    up: Option<UpAxis>,
    /// Factor from file units to metres (e.g. 0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

impl SceneArgs {
    fn load(&self) -> Result<Scene> {
        Scene::load(
            &self.scene,
            &LoadOptions {
                up: self.up,
                scale: self.scale,
            },
        )
    }
}

#[derive(Subcommand)]
enum SceneCommand {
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
struct CameraArgs {
    /// Image width, pixels.
    #[arg(long, default_value_t = camera::DEFAULT_WIDTH)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = camera::DEFAULT_HEIGHT)]
    height: u32,
    /// Horizontal field of view, degrees (square pixels).
    #[arg(long, default_value_t = camera::DEFAULT_FOV_DEG)]
    fov_deg: f32,
    /// Sensor range (largest z-depth reported), metres.
    #[arg(long, default_value_t = camera::DEFAULT_MAX_DEPTH_M)]
    max_depth: f32,
}

impl CameraArgs {
    fn intrinsics(&self) -> Result<Intrinsics> {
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
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Camera pose x,y,z[,yaw_deg[,pitch_deg]] (metres, degrees; yaw 0 looks along +X).
    /// Repeat for several frames. Default: the scene's start poses.
    #[arg(long = "pose", allow_hyphen_values = true)]
    poses: Vec<String>,
    #[command(flatten)]
    camera: CameraArgs,
    /// Apply the noisy-depth model (monocular-estimate stand-in).
    #[arg(long)]
    noise: bool,
    /// Seed of the depth noise.
    #[arg(long, default_value_t = 0)]
    noise_seed: u64,
    /// Render with the GPU kernels or their CPU twins.
    #[arg(long, value_enum, default_value = "gpu")]
    device: jobs::Device,
    /// Output folder.
    #[arg(long, default_value = "out/render")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum ProfileCommand {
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
        presets: Vec<scage::anomaly::delta_net::Preset>,
        /// Backends, comma separated (flex, wgpu).
        #[arg(long, value_delimiter = ',', default_value = "flex,wgpu")]
        backends: Vec<scage::anomaly::backend::Backend>,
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

fn gpu(cli: &Cli) -> Result<GpuContext> {
    let options = GpuOptions::default().with_overrides(cli.adapter.clone(), cli.backend.clone())?;
    let ctx = GpuContext::new(&options)?;
    eprintln!("scage: using GPU adapter {}", ctx.describe());
    Ok(ctx)
}

fn print_json<T: serde::Serialize>(value: &T) {
    use std::io::Write;
    // A closed pipe (e.g. `| head`) is not an error worth a panic.
    let _ = writeln!(
        std::io::stdout(),
        "{}",
        serde_json::to_string_pretty(value).expect("serialisable")
    );
}

fn parse_size(s: &str) -> Result<[f32; 2]> {
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    let bad = || Error::invalid("--size", format!("{s:?}; expected WxL in metres, e.g. 9x7"));
    if parts.len() != 2 {
        return Err(bad());
    }
    Ok([
        parts[0].trim().parse().map_err(|_| bad())?,
        parts[1].trim().parse().map_err(|_| bad())?,
    ])
}

fn run(cli: &Cli) -> Result<()> {
    match &cli.command {
        Command::Adapters => {
            let options = GpuOptions::default().with_overrides(None, cli.backend.clone())?;
            let adapters = context::list_adapters(options.backends);
            if adapters.is_empty() {
                return Err(Error::NoAdapter {
                    details: "none listed".into(),
                });
            }
            for a in adapters {
                println!("{}", context::describe_adapter(&a));
            }
        }
        Command::Scene(SceneCommand::List) => {
            for s in scage::scene::suite::all_named() {
                println!(
                    "proc:{:<10} {:>5.1} x {:>4.1} m, {} rooms, budget {:>3} steps — {}",
                    s.name,
                    s.spec.size_m[0],
                    s.spec.size_m[1],
                    s.spec.rooms,
                    s.step_budget,
                    s.description
                );
            }
        }
        Command::Scene(SceneCommand::Info(args)) => print_json(&jobs::scene_info(&args.load()?)),
        Command::Scene(SceneCommand::Generate {
            seed,
            rooms,
            size,
            out,
        }) => {
            let mut spec = ApartmentSpec::random(*seed);
            if let Some(r) = rooms {
                spec.rooms = *r;
            }
            if let Some(s) = size {
                spec.size_m = parse_size(s)?;
            }
            let scene = Scene::from_spec(
                &format!("proc:seed={seed}"),
                &spec,
                scage::scene::DEFAULT_STEP_BUDGET,
            )?;
            jobs::scene_export(&scene, out)?;
            print_json(&jobs::scene_info(&scene));
        }
        Command::Scene(SceneCommand::Export { scene, out }) => {
            jobs::scene_export(&scene.load()?, out)?;
            eprintln!("scage: wrote {}", out.display());
        }
        Command::Render(args) => {
            let scene = args.scene.load()?;
            let poses = parse_poses(&args.poses)?;
            let ctx = match args.device {
                jobs::Device::Gpu => Some(gpu(cli)?),
                jobs::Device::Cpu => None,
            };
            let job = jobs::RenderJob {
                poses,
                intrinsics: args.camera.intrinsics()?,
                noise: args
                    .noise
                    .then_some((DepthNoise::default(), args.noise_seed)),
                device: args.device,
                out_dir: args.out.clone(),
            };
            let summary = jobs::render(ctx.as_ref(), &scene, &job)?;
            eprintln!(
                "scage: wrote {} frame(s) of {} to {}",
                summary.frames.len(),
                scene.name,
                args.out.display()
            );
        }
        Command::Map(args) => {
            let scene = args.scene.load()?;
            let poses = parse_poses(&args.poses)?;
            let ctx = gpu(cli)?;
            let job = jobs::MapJob {
                poses,
                spin: args.spin,
                intrinsics: args.camera.intrinsics()?,
                map: args.map.config(),
                noise: args.noise.then_some((DepthNoise::default(), args.seed)),
                out_dir: args.out.clone(),
                seed: args.seed,
            };
            let summary = jobs::map(&ctx, &scene, &job)?;
            eprintln!(
                "scage: {} frames of {}: coverage {:.1} %, Chamfer {:.3} x 1e-3 m²; wrote {}",
                summary.frames,
                scene.name,
                100.0 * summary.coverage,
                summary.surface.chamfer_e3,
                args.out.display()
            );
        }
        Command::Anomalies(args) => {
            let scene = args.scene.load()?;
            let poses = parse_poses(&args.poses)?;
            let ctx = gpu(cli)?;
            let m = args.model.load(Some(&ctx))?;
            let mut scorer = scage::anomaly::chunks::AnomalyScorer::new(
                m.model,
                m.meta,
                m.device,
                Default::default(),
            );
            let job = jobs::anomalies::AnomalyJob {
                poses,
                spin: args.spin,
                intrinsics: args.camera.intrinsics()?,
                map: scage::map::MapConfig::default(),
                score: Default::default(),
                out_dir: args.out.clone(),
                evaluate: args.evaluate,
                pca_level: args.pca_level,
                seed: args.seed,
            };
            print_json(&jobs::anomalies::anomalies(
                &ctx,
                &scene,
                &mut scorer,
                &job,
            )?);
        }
        Command::Explore(args) => {
            let scene = args.scene.load()?;
            let ctx = gpu(cli)?;
            let spec = jobs::explore::PolicySpec {
                kind: args.policy,
                utility: args.utility,
                lookahead: args.lookahead,
                noisy: args.noise,
            };
            let model = match args.policy {
                scage::policy::PolicyKind::Scage => Some(args.model.load(Some(&ctx))?),
                _ => None,
            };
            let cfg = scage::explore::EpisodeConfig {
                step_budget: args.steps,
                seed: args.seed,
                noise: args.noise.then(DepthNoise::default),
                intrinsics: args.camera.intrinsics()?,
                dump_dir: args.dump_anomalies.then(|| args.out.join("anomalies")),
                ..Default::default()
            };
            let r = jobs::explore::explore(
                &ctx,
                &scene,
                args.start,
                &spec,
                model.as_ref(),
                &cfg,
                &args.out,
            )?;
            eprintln!(
                "scage: {} on {} from start {}: {} steps, coverage {:.1} %, Chamfer {:.2} x 1e-3 m², path {:.1} m ({}); wrote {}",
                r.policy,
                scene.name,
                args.start,
                r.steps,
                100.0 * r.coverage,
                r.surface.chamfer_e3,
                r.path_length_m,
                r.stop_reason,
                args.out.display()
            );
        }
        Command::Train(args) => {
            let ctx = match args.nn_backend {
                scage::anomaly::backend::Backend::Flex => None,
                _ => Some(gpu(cli)?),
            };
            let md = scage::anomaly::backend::choose_device(ctx.as_ref(), args.nn_backend)?;
            eprintln!("scage: training on {}", md.description);
            let cfg = scage::anomaly::train::TrainConfig {
                model: scage::anomaly::delta_net::DeltaNetConfig::preset(args.preset),
                data: scage::anomaly::data::DataConfig {
                    chunk_points: args.chunk_points,
                    ..Default::default()
                },
                scenes: args.scenes,
                mesh_dirs: args.mesh_dirs.clone(),
                steps: args.steps,
                batch: args.batch,
                learning_rate: args.lr,
                warmup_steps: args.warmup,
                weight_decay: args.weight_decay,
                seed: args.seed,
                checkpoint_every: args.checkpoint_every,
                recipe: std::env::args().collect::<Vec<_>>().join(" "),
            };
            print_json(&scage::anomaly::train::train(
                &cfg,
                &args.out,
                args.resume,
                &md,
            )?);
        }
        Command::Profile(ProfileCommand::Map {
            scene,
            camera,
            frames,
            pose,
            candidates,
            grid,
            repeats,
        }) => {
            let scene = scene.load()?;
            let poses = profile_matrices(&scene, pose, *frames)?;
            let ctx = gpu(cli)?;
            print_json(&jobs::profile_map(
                &ctx,
                &scene,
                &camera.intrinsics()?,
                &poses,
                *candidates,
                *grid,
                *repeats,
            )?);
        }
        Command::Profile(ProfileCommand::DeltaNet {
            presets,
            backends,
            chunk_points,
            batch,
            repeats,
            no_train,
        }) => {
            let ctx = if backends
                .iter()
                .any(|b| *b != scage::anomaly::backend::Backend::Flex)
            {
                Some(gpu(cli)?)
            } else {
                None
            };
            print_json(&jobs::profile_net::profile_delta_net(
                ctx.as_ref(),
                presets,
                backends,
                *chunk_points,
                *batch,
                *repeats,
                !no_train,
            )?);
        }
        Command::Profile(ProfileCommand::Render {
            scene,
            camera,
            poses,
            pose,
            repeats,
        }) => {
            let scene = scene.load()?;
            let matrices = profile_matrices(&scene, pose, *poses)?;
            let ctx = gpu(cli)?;
            print_json(&jobs::profile_render(
                &ctx,
                &scene,
                &camera.intrinsics()?,
                &matrices,
                *repeats,
            )?);
        }
        Command::Bench(args) => bench(cli, args)?,
    }
    Ok(())
}

fn bench(cli: &Cli, args: &BenchArgs) -> Result<()> {
    use scage::eval::bench;
    let out = match &args.command {
        Some(BenchCommand::Merge { shards, out }) => {
            let n = bench::merge(shards, out)?;
            eprintln!("scage: merged {n} new episode(s) into {}", out.display());
            out
        }
        Some(BenchCommand::Report { out }) => out,
        None => {
            let a = &args.run;
            let suite = bench::Suite::load(&a.suite)?;
            let mut labels: Vec<String> = a
                .policies
                .split(',')
                .map(|p| p.trim().to_string())
                .filter(|p| !p.is_empty())
                .collect();
            if a.ablations {
                for l in ["scage[s]", "scage[s/d]", "scage[g/d]", "scage+lookahead"] {
                    if !labels.iter().any(|x| x == l) {
                        labels.push(l.to_string());
                    }
                }
            }
            let policies = labels
                .iter()
                .map(|l| jobs::explore::PolicySpec::parse(l))
                .collect::<Result<Vec<_>>>()?;
            if policies.is_empty() {
                return Err(Error::invalid(
                    "--policies",
                    "empty; expected e.g. scage,frontier,nbvp",
                ));
            }
            if a.starts == 0 || a.runs == 0 {
                return Err(Error::invalid("--starts/--runs", "expected at least 1"));
            }
            let shard = match &a.shard {
                Some(s) => bench::parse_shard(s)?,
                None => bench::shard_from_env().unwrap_or((0, 1)),
            };
            let ctx = gpu(cli)?;
            let model = if policies
                .iter()
                .any(|p| p.kind == scage::policy::PolicyKind::Scage)
            {
                Some(a.model.load(Some(&ctx))?)
            } else {
                None
            };
            let episodes = bench::plan_episodes(&suite, &policies, a.starts, a.runs);
            let template = scage::explore::EpisodeConfig {
                step_budget: a.steps,
                ..Default::default()
            };
            let (ran, skipped) = bench::run_bench(
                &ctx,
                &suite,
                &episodes,
                model.as_ref(),
                &template,
                &a.out,
                shard,
            )?;
            eprintln!(
                "scage: bench {} shard {}/{}: ran {ran} episode(s), {skipped} already done",
                suite.name, shard.0, shard.1
            );
            &a.out
        }
    };
    let rep = bench::write_report(out)?;
    eprintln!(
        "scage: report of {} scene(s) × {} policies in {}/report.md",
        rep.scenes.len(),
        rep.policies.len(),
        out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("scage: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Profiling poses: the `--pose` values, or `n` yaw steps around the start poses.
fn profile_matrices(scene: &Scene, pose: &[String], n: usize) -> Result<Vec<glam::Mat4>> {
    if pose.is_empty() {
        return Ok(jobs::profile_poses(scene, n.max(1)));
    }
    Ok(parse_poses(pose)?
        .iter()
        .map(|p| p.world_from_camera())
        .collect())
}

/// The `--pose` values, parsed.
fn parse_poses(poses: &[String]) -> Result<Vec<Pose>> {
    poses.iter().map(|p| Pose::parse(p)).collect()
}
