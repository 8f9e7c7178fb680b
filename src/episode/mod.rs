//! episode: one exploration episode, the paper's loop. The loop owns the
//! simulator (`sim`: camera, ground truth) and the robot (its pose, its map);
//! per iteration the policy, given only a [`PlanContext`], picks a target (a
//! view and a path through known-free space); the robot executes the path in
//! increments of at most 0.3 m / 0.3 rad, capturing one frame per step:
//! render depth → (noise) → back-project → integrate → metrics. The episode
//! ends at the step budget or after `max_idle` iterations without a valid
//! target. The loop times every stage ([`StageTimes`]).

use std::path::PathBuf;

pub mod planning;

use planning::{PlanInputs, body_free_ray_ends, plan_on_map};

use glam::Vec3;
use rand::{Rng, SeedableRng};

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::map::depth_align::{DepthAlignConfig, ScaleEstimate, estimate_scale, scaled};
use crate::map::voxel_map::{MapStats, TableGrowth};
use crate::map::{CpuVoxelMap, MapChoice, MapConfig, MapView, RobotMap};
pub use crate::policy::StageTimes;
use crate::policy::registry::{LoadedModel, PolicyConfigs, PolicySpec, make_policy};
use crate::policy::{Policy, RobotLimits, Stage, StageClock, Target};
use crate::scene::bvh::FlatBvh;
use crate::scene::{FreeSpaceRule, Scene};
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sim::metrics::SurfaceMetrics;
use crate::sim::noise::DepthNoise;
use crate::sim::{Background, Judge, RendererChoice, SimCamera};

/// The free-flying camera robot.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotConfig {
    /// Collision radius against non-free voxels, metres.
    pub radius_m: f32,
    /// Allowed heights above the explore bounds' floor, metres.
    pub height_band_m: (f32, f32),
    pub max_step_m: f32,
    pub max_turn_rad: f32,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.2,
            height_band_m: (0.4, 1.8),
            max_step_m: 0.3,
            max_turn_rad: 0.3,
        }
    }
}

/// Settings of one episode.
#[derive(Clone, Debug)]
pub struct EpisodeConfig {
    /// Frames to capture; `None` uses the scene's budget.
    pub step_budget: Option<u32>,
    pub seed: u64,
    pub noise: Option<DepthNoise>,
    /// Scale each frame onto the map before integrating it (`+align`,
    /// beyond the paper; [`crate::map::depth_align`]); `None`: integrate
    /// frames as measured.
    pub depth_align: Option<DepthAlignConfig>,
    pub intrinsics: Intrinsics,
    pub map: MapConfig,
    pub robot: RobotConfig,
    /// Stop after this many consecutive iterations without a target.
    pub max_idle: u32,
    /// Compute Chamfer every this many steps (and at the end); `None`: at
    /// [`CHAMFER_CURVE_POINTS`] evenly spaced steps of the budget, the last
    /// one at the end. Chamfer is a nearest-neighbour pass over all of P̃
    /// and the GT samples, the costliest metric, so it is not a per-step curve.
    pub chamfer_every: Option<u32>,
    /// Optional folder for per-iteration dumps (anomaly maps).
    pub dump_dir: Option<PathBuf>,
    /// Margin of the planners' clearance grid around the observed blocks, metres.
    pub clearance_margin_m: f32,
    /// The box the robot is told to explore (world frame, metres); `None`:
    /// the scene's explorable bounds, as an operator would give a building's
    /// extent. Planners take the floor height and the clearance grid's
    /// extent from it; they never see the scene itself.
    pub explore_box: Option<crate::geom::Aabb>,
    /// Settings of the policies (`run_spec` builds the policy from them).
    pub policies: PolicyConfigs,
    /// Yaw turned after an iteration without a target, radians (about 86°; set by
    /// hand, not tuned).
    pub idle_turn_rad: f32,
    /// Which implementation renders the simulated depth.
    pub renderer: RendererChoice,
    /// Which side integrates the robot's map.
    pub map_choice: MapChoice,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            step_budget: None,
            seed: 0,
            noise: None,
            depth_align: None,
            intrinsics: Intrinsics::default(),
            map: MapConfig::default(),
            robot: RobotConfig::default(),
            max_idle: 3,
            chamfer_every: None,
            dump_dir: None,
            clearance_margin_m: 0.3,
            idle_turn_rad: 1.5,
            policies: PolicyConfigs::default(),
            explore_box: None,
            renderer: RendererChoice::Auto,
            map_choice: MapChoice::Auto,
        }
    }
}

/// One captured frame.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct StepRecord {
    pub step: u32,
    pub position: Vec3,
    pub yaw_rad: f32,
    pub pitch_rad: f32,
    pub coverage: f64,
    /// Chamfer ×10⁻³ m² when computed at this step.
    pub chamfer_e3: Option<f64>,
    pub path_length_m: f32,
    /// The depth alignment's frame-wide factor (`None`: alignment off, or
    /// too few samples to align this frame).
    pub depth_scale: Option<f32>,
}

/// What an episode produced.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct EpisodeResult {
    pub scene: String,
    pub policy: String,
    pub start: usize,
    pub seed: u64,
    pub steps: u32,
    pub step_budget: u32,
    pub iterations: u32,
    /// Fraction of GT free space observed at the end (free or occupied).
    pub coverage: f64,
    /// Fraction of GT free space held in a state ground truth agrees with
    /// at the end ([`crate::sim::metrics::correct_coverage`]): without the
    /// occupied voxels that depth noise scatters into free space. `None` in
    /// episodes written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correct_coverage: Option<f64>,
    /// The ground truth's free-space rule that coverage and Chamfer were
    /// measured under (recorded only when it is not `flood`).
    #[serde(default, skip_serializing_if = "FreeSpaceRule::is_flood")]
    pub free_space: FreeSpaceRule,
    pub surface: SurfaceMetrics,
    pub path_length_m: f32,
    pub stop_reason: String,
    /// The policy's settings in this episode.
    #[serde(default)]
    pub policy_config: serde_json::Value,
    /// The policy's counters ([`Policy::stats_json`]).
    #[serde(default)]
    pub policy_stats: serde_json::Value,
    /// The GPU adapter and host CPU the episode ran on. An episode is
    /// reproducible on the same adapter and CPU; llvmpipe compiles its
    /// kernels for the host CPU, and on another CPU model the same seed may
    /// give a slightly different episode.
    #[serde(default)]
    pub ran_on: String,
    /// The code that ran it ([`CODE_VERSION`]; empty in episodes written
    /// before it was recorded).
    #[serde(default)]
    pub code_version: String,
    pub seconds: f64,
    pub steps_per_s: f64,
    pub timing: StageTimes,
    /// The GPU map's table sizes and counters at the end (its peaks).
    #[serde(default)]
    pub map: Option<MapStats>,
    /// Which side integrated the map: `gpu` (the kernels) or `cpu` (the
    /// twin, [`MapChoice`]); empty in episodes written before the choice.
    #[serde(default)]
    pub map_integrated_on: String,
    /// What the depth alignment did (`None` when it was off).
    #[serde(default)]
    pub depth_align: Option<AlignSummary>,
    /// Coverage (fraction) after each step: the report's curves, AUC and milestones.
    #[serde(default)]
    pub coverage_curve: Vec<f32>,
    /// `(step, Chamfer ×10⁻³)` at the steps where Chamfer was computed.
    #[serde(default)]
    pub chamfer_curve: Vec<(u32, f64)>,
    #[serde(skip)]
    pub records: Vec<StepRecord>,
    /// Every table growth of the episode (`map_growth.csv`).
    #[serde(skip)]
    pub growth_log: Vec<TableGrowth>,
}

/// What the depth alignment did over an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AlignSummary {
    /// Frames whose depths were scaled.
    pub frames_aligned: u32,
    /// Frames left as measured (too few samples).
    pub frames_left: u32,
    /// Mean |scale − 1| over the aligned frames.
    pub mean_abs_correction: f64,
    /// Largest |scale − 1|.
    pub max_abs_correction: f64,
}

impl AlignSummary {
    fn add(&mut self, est: &ScaleEstimate) {
        if !est.aligned {
            self.frames_left += 1;
            return;
        }
        let c = (est.scale as f64 - 1.0).abs();
        let n = self.frames_aligned as f64;
        self.mean_abs_correction = (self.mean_abs_correction * n + c) / (n + 1.0);
        self.max_abs_correction = self.max_abs_correction.max(c);
        self.frames_aligned += 1;
    }
}

/// What an [`EpisodeObserver`] sees after each captured frame.
pub struct FrameView<'e> {
    /// Frames captured so far (1-based index of this one).
    pub step: u32,
    pub budget: u32,
    /// The robot's map after integrating this frame.
    pub map: &'e dyn MapView,
    /// Where the frame was taken.
    pub robot: Pose,
    pub intrinsics: &'e Intrinsics,
    /// The target being followed (`None` during the start turn and idle turns).
    pub target: Option<&'e Target>,
    /// Every step so far, this one last.
    pub records: &'e [StepRecord],
    /// The box the robot was told to explore.
    pub explore_box: crate::geom::Aabb,
}

/// Watches an episode frame by frame (`episode.gif`); it sees what the robot
/// knows and cannot change the episode.
pub trait EpisodeObserver {
    fn frame(&mut self, view: &FrameView) -> Result<()>;
}

/// An episode in progress: the simulator (camera and judge) on one side,
/// the robot (its pose, its map, its gain kernel) on the other. Policies get
/// only a [`PlanContext`] built from the robot's side.
struct Episode<'a> {
    ctx: &'a GpuContext,
    cfg: &'a EpisodeConfig,
    camera: SimCamera,
    judge: Judge,
    map: RobotMap,
    robot: Pose,
    records: Vec<StepRecord>,
    clock: StageClock,
    path_length_m: f32,
    budget: u32,
    /// Lowest and highest allowed camera height, metres.
    band: (f32, f32),
    /// The box the robot is told to explore ([`EpisodeConfig::explore_box`]).
    explore_box: crate::geom::Aabb,
    /// Surface metrics being computed in the background: the index of the
    /// step's record and the metrics of P̃ as it was after that step.
    pending_surface: Vec<(usize, Background<SurfaceMetrics>)>,
    /// The target being followed.
    target: Option<Target>,
    observer: Option<&'a mut dyn EpisodeObserver>,
    /// Counts of the depth alignment, when it is on.
    align_summary: Option<AlignSummary>,
}

/// Checks a start pose: finite, within bounds and height band, not inside an obstacle.
pub fn check_start(scene: &Scene, bvh: &FlatBvh, pose: &Pose, robot: &RobotConfig) -> Result<()> {
    pose.validate("start pose")?;
    let p = pose.position;
    let b = scene.explore_bounds;
    if !b.contains(p) {
        return Err(Error::invalid(
            "start pose",
            format!(
                "{p} is outside the scene's explorable bounds {}..{} (metres)",
                b.min, b.max
            ),
        ));
    }
    let (lo, hi) = (
        b.min.z + robot.height_band_m.0,
        b.min.z + robot.height_band_m.1,
    );
    if !(lo - 1e-3..=hi + 1e-3).contains(&p.z) {
        return Err(Error::invalid(
            "start pose",
            format!(
                "height {:.2} m is outside the robot's band {lo:.2}..{hi:.2} m",
                p.z
            ),
        ));
    }
    // Inside an obstacle: a surface within the robot's radius in any of 26 directions.
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                let d = Vec3::new(dx as f32, dy as f32, dz as f32);
                if d == Vec3::ZERO {
                    continue;
                }
                if let Some(h) = bvh.cast_ray(p, d.normalize(), robot.radius_m) {
                    return Err(Error::invalid(
                        "start pose",
                        format!(
                            "{p} is inside or touching an obstacle (surface {:.2} m away, robot radius {} m)",
                            h.t, robot.radius_m
                        ),
                    ));
                }
            }
        }
    }
    if let Some(apt) = &scene.procedural
        && apt.clearance(p) < robot.radius_m
    {
        return Err(Error::invalid(
            "start pose",
            format!("{p} is inside an obstacle"),
        ));
    }
    Ok(())
}

impl<'a> Episode<'a> {
    fn new(
        ctx: &'a GpuContext,
        scene: &Scene,
        cfg: &'a EpisodeConfig,
        start: Pose,
    ) -> Result<Self> {
        let camera =
            SimCamera::with_renderer(ctx, scene, cfg.noise.map(|n| (n, cfg.seed)), cfg.renderer)?;
        check_start(scene, &camera.bvh, &start, &cfg.robot)?;
        cfg.map.check_range(cfg.intrinsics.max_depth_m)?;
        if let Some(align) = &cfg.depth_align {
            align.validate()?;
        }
        let judge = Judge::new(scene, cfg.map.voxel_size_m, cfg.seed)?;
        // The robot is told the box to explore; its floor is the box's bottom.
        let explore_box = cfg.explore_box.unwrap_or(scene.explore_bounds);
        let floor = explore_box.min.z;
        Ok(Self {
            ctx,
            cfg,
            camera,
            judge,
            map: RobotMap::new(ctx, cfg.map, cfg.map_choice)?,
            robot: start,
            records: Vec::new(),
            clock: StageClock::default(),
            path_length_m: 0.0,
            budget: cfg.step_budget.unwrap_or(scene.step_budget).max(1),
            band: (
                floor + cfg.robot.height_band_m.0,
                floor + cfg.robot.height_band_m.1,
            ),
            explore_box,
            pending_surface: Vec::new(),
            target: None,
            observer: None,
            align_summary: None,
        })
    }

    fn steps(&self) -> u32 {
        self.records.len() as u32
    }

    fn budget_left(&self) -> bool {
        self.steps() < self.budget
    }

    /// Captures one frame at the robot's pose and integrates it.
    fn capture(&mut self) -> Result<()> {
        self.clock.restart();
        let frame = self.camera.capture(
            self.ctx,
            &self.cfg.intrinsics,
            self.robot.world_from_camera(),
            self.steps() as u64,
        )?;
        self.clock.lap(Stage::Render);
        let mut depth_scale = None;
        let frame = match &self.cfg.depth_align {
            Some(align) => {
                let est = estimate_scale(&frame, self.map.mirror(), align)?;
                self.align_summary.get_or_insert_default().add(&est);
                if est.aligned {
                    depth_scale = Some(est.scale);
                    scaled(&frame, &est)
                } else {
                    frame
                }
            }
            None => frame,
        };
        self.map
            .integrate_frames(self.ctx, std::slice::from_ref(&frame), true)?;
        self.clock.lap(Stage::Integrate);
        self.judge
            .observe(self.map.mirror(), self.map.last_touched());
        let step = self.steps() + 1;
        if chamfer_due(step, self.budget, self.cfg.chamfer_every) {
            // The last step's metrics are waited for at once: computed here,
            // on every core, instead of on one in the background.
            let job = if step == self.budget {
                Background::ready(self.judge.surface_metrics(self.map.mirror()))
            } else {
                self.judge.surface_metrics_later(self.map.mirror())
            };
            self.pending_surface.push((self.records.len(), job));
        }
        self.records.push(StepRecord {
            step,
            position: self.robot.position,
            yaw_rad: self.robot.yaw_rad,
            pitch_rad: self.robot.pitch_rad,
            coverage: self.judge.coverage(),
            // Filled in when the background computation is joined.
            chamfer_e3: None,
            path_length_m: self.path_length_m,
            depth_scale,
        });
        self.clock.lap(Stage::Metrics);
        if let Some(observer) = self.observer.as_deref_mut() {
            observer.frame(&FrameView {
                step,
                budget: self.budget,
                map: self.map.mirror(),
                robot: self.robot,
                intrinsics: &self.cfg.intrinsics,
                target: self.target.as_ref(),
                records: &self.records,
                explore_box: self.explore_box,
            })?;
        }
        Ok(())
    }

    /// Marks the robot's own body (a sphere of the collision radius plus two
    /// voxels) as observed free, as a robot knows the space it stands in is
    /// free: the camera never sees the voxels right above and below it, so
    /// without this no plan could start. Integrated as free-to-range rays from
    /// the robot's position, through the same map update as depth frames.
    fn clear_body(&mut self) -> Result<()> {
        self.clock.restart();
        let radius = self.cfg.robot.radius_m + 2.0 * self.cfg.map.voxel_size_m;
        let o = self.robot.position;
        let ends = body_free_ray_ends(o, radius);
        self.map.integrate_ray_ends(self.ctx, &ends, &[o])?;
        self.clock.lap(Stage::Integrate);
        Ok(())
    }

    /// Turns toward (yaw, pitch) by at most the robot's turn rate, capturing a frame per step.
    fn turn_to(&mut self, yaw: f32, pitch: f32) -> Result<()> {
        let max = self.cfg.robot.max_turn_rad;
        loop {
            let dyaw = wrap_angle(yaw - self.robot.yaw_rad);
            let dpitch = pitch - self.robot.pitch_rad;
            if dyaw.abs() < 1e-3 && dpitch.abs() < 1e-3 {
                return Ok(());
            }
            if !self.budget_left() {
                return Ok(());
            }
            let n = (dyaw.abs().max(dpitch.abs()) / max).ceil().max(1.0);
            self.robot.yaw_rad = wrap_angle(self.robot.yaw_rad + dyaw / n);
            self.robot.pitch_rad += dpitch / n;
            self.capture()?;
        }
    }

    /// Follows `path` (robot position first) in increments of at most the
    /// step and turn limits, facing along the motion, then turns to `look`.
    /// Stops early when the next position is no longer known free. Returns
    /// false when it had to stop early.
    fn follow(&mut self, target: &Target) -> Result<bool> {
        let r = self.cfg.robot.radius_m;
        for w in target.path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d = b - a;
            if d.length() < 1e-4 {
                continue;
            }
            let heading = d.y.atan2(d.x);
            if d.truncate().length() > 0.05 {
                self.turn_to(heading, 0.0)?;
            }
            let n = (d.length() / self.cfg.robot.max_step_m).ceil().max(1.0) as usize;
            for i in 1..=n {
                if !self.budget_left() {
                    return Ok(true);
                }
                let next = a + d * (i as f32 / n as f32);
                if !self.map.mirror().sphere_free(next, r).unwrap_or(false) {
                    return Ok(false);
                }
                self.path_length_m += self.robot.position.distance(next);
                self.robot.position = next;
                self.capture()?;
            }
        }
        self.turn_to(target.pose.yaw_rad, target.pose.pitch_rad)?;
        if target.look_around {
            let start = self.robot.yaw_rad;
            let steps = (std::f32::consts::TAU / self.cfg.robot.max_turn_rad).ceil() as usize;
            for i in 1..=steps {
                if !self.budget_left() {
                    break;
                }
                self.robot.yaw_rad =
                    wrap_angle(start + std::f32::consts::TAU * i as f32 / steps as f32);
                self.capture()?;
            }
        }
        Ok(true)
    }

    /// Every policy starts the same way: its body known free, a frame, then a full turn.
    fn start_sequence(&mut self) -> Result<()> {
        self.clear_body()?;
        self.capture()?;
        let max_turn = self.cfg.robot.max_turn_rad;
        let turn = std::f32::consts::TAU / (std::f32::consts::TAU / max_turn).ceil();
        let start_yaw = self.robot.yaw_rad;
        for i in 1..(std::f32::consts::TAU / turn).round() as usize {
            if !self.budget_left() {
                break;
            }
            self.robot.yaw_rad = wrap_angle(start_yaw + turn * i as f32);
            self.capture()?;
        }
        Ok(())
    }

    /// Asks `policy` for a target with what the robot knows now.
    fn plan(
        &mut self,
        policy: &mut dyn Policy,
        seed: u64,
        iteration: u32,
    ) -> Result<Option<Target>> {
        let inputs = PlanInputs {
            robot: self.robot,
            limits: RobotLimits {
                radius_m: self.cfg.robot.radius_m,
                height_band_m: self.band,
            },
            sensor: self.cfg.intrinsics,
            explore_box: self.explore_box,
            clearance_margin_m: self.cfg.clearance_margin_m,
            seed,
            iteration,
            dump_dir: self.cfg.dump_dir.as_deref(),
        };
        plan_on_map(self.ctx, &self.map, policy, &inputs, &mut self.clock)
    }
}

/// Chamfer curve points when no interval is set: a quarter, half,
/// three quarters of the budget and its end.
pub const CHAMFER_CURVE_POINTS: u32 = 4;

/// Whether Chamfer is computed after `step` (1-based) of `budget`.
pub fn chamfer_due(step: u32, budget: u32, every: Option<u32>) -> bool {
    if step == budget {
        return true;
    }
    match every {
        Some(n) => step.is_multiple_of(n.max(1)),
        None => {
            (1..CHAMFER_CURVE_POINTS).any(|k| step == (budget * k).div_ceil(CHAMFER_CURVE_POINTS))
        }
    }
}

/// The commit this binary was built from (`git describe --always --dirty`,
/// stamped by build.rs; `unknown` when built outside a git checkout).
pub const CODE_VERSION: &str = env!("SCAGE_CODE_VERSION");

/// The host CPU's model name (Linux: /proc/cpuinfo), or "unknown CPU".
pub fn host_cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string())
}

/// Angle in (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let mut x = (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI;
    if x <= -std::f32::consts::PI {
        x += t;
    }
    x
}

/// Where an episode starts.
#[derive(Clone, Copy, Debug)]
pub enum Start {
    /// The scene's start pose number `n`; a mesh without listed start poses
    /// starts at its default pose for `n = 0`.
    Listed(usize),
    /// An explicit pose, reported as start `label`.
    Pose { pose: Pose, label: usize },
}

impl Start {
    /// The pose and the start number the result reports.
    fn resolve(self, scene: &Scene) -> Result<(Pose, usize)> {
        match self {
            Start::Pose { pose, label } => Ok((pose, label)),
            Start::Listed(0) if scene.start_poses.is_empty() => Ok((scene.default_pose(), 0)),
            Start::Listed(n) => {
                let pose = *scene.start_poses.get(n).ok_or_else(|| {
                    Error::invalid(
                        "--start",
                        format!(
                            "{n}; {} has {} start poses",
                            scene.name,
                            scene.start_poses.len()
                        ),
                    )
                })?;
                Ok((pose, n))
            }
        }
    }
}

/// Runs one episode of `policy` from `start`, calling `observer` (if any)
/// after every frame; returns the result and the final map.
pub fn run_episode(
    ctx: &GpuContext,
    scene: &Scene,
    start: Start,
    cfg: &EpisodeConfig,
    policy: &mut dyn Policy,
    observer: Option<&mut dyn EpisodeObserver>,
) -> Result<(EpisodeResult, CpuVoxelMap)> {
    let (pose, start) = start.resolve(scene)?;
    let t0 = std::time::Instant::now();
    let mut ep = Episode::new(ctx, scene, cfg, pose)?;
    // Shorten the trait object's lifetime to the episode's (a coercion
    // that does not happen inside an Option by itself).
    ep.observer = observer.map(|o| o as &mut dyn EpisodeObserver);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xe9_1502);
    ep.start_sequence()?;
    let bar = crate::progress::progress(ep.budget as u64, policy.name());
    let mut idle = 0;
    let mut iterations = 0;
    let mut stop_reason = "step budget".to_string();
    while ep.budget_left() {
        iterations += 1;
        bar.set_position(ep.steps() as u64);
        bar.set_message(format!(
            "{} {:.0}%",
            policy.name(),
            100.0 * ep.judge.coverage()
        ));
        let seed = rng.random::<u64>();
        match ep.plan(policy, seed, iterations)? {
            Some(t) => {
                idle = 0;
                ep.target = Some(t.clone());
                ep.follow(&t)?;
                ep.target = None;
            }
            None => {
                idle += 1;
                if idle >= cfg.max_idle {
                    stop_reason = format!("no valid target for {idle} iterations");
                    break;
                }
                // Look somewhere else before asking again.
                let yaw = ep.robot.yaw_rad + cfg.idle_turn_rad;
                ep.turn_to(yaw, 0.0)?;
            }
        }
    }
    bar.finish_and_clear();
    ep.clock.restart();
    let mut last_surface = None;
    for (record, job) in std::mem::take(&mut ep.pending_surface) {
        let m = job.wait();
        ep.records[record].chamfer_e3 = Some(m.chamfer_e3);
        last_surface = Some((record, m));
    }
    // The map has not changed since a Chamfer at the last step.
    let surface = match last_surface {
        Some((record, m)) if record + 1 == ep.records.len() => m,
        _ => ep.judge.surface_metrics(ep.map.mirror()),
    };
    let correct_coverage = ep.judge.correct_coverage(ep.map.mirror());
    ep.clock.lap(Stage::Metrics);
    if let Some(last) = ep.records.last_mut() {
        last.chamfer_e3 = Some(surface.chamfer_e3);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let result = EpisodeResult {
        scene: scene.name.clone(),
        policy: policy.name().to_string(),
        start,
        seed: cfg.seed,
        steps: ep.steps(),
        step_budget: ep.budget,
        iterations,
        coverage: ep.judge.coverage(),
        correct_coverage: Some(correct_coverage),
        free_space: scene.free_space,
        surface,
        path_length_m: ep.path_length_m,
        stop_reason,
        policy_config: policy.config_json(),
        policy_stats: policy.stats_json(),
        ran_on: format!("{} on {}", ctx.describe(), host_cpu()),
        code_version: CODE_VERSION.to_string(),
        seconds,
        steps_per_s: ep.steps() as f64 / seconds,
        timing: ep.clock.times(),
        map: Some(ep.map.stats()),
        map_integrated_on: ep.map.kind().to_string(),
        depth_align: ep.align_summary,
        coverage_curve: ep.records.iter().map(|r| r.coverage as f32).collect(),
        chamfer_curve: ep
            .records
            .iter()
            .filter_map(|r| r.chamfer_e3.map(|c| (r.step, c)))
            .collect(),
        records: ep.records,
        growth_log: ep.map.growth_log().to_vec(),
    };
    Ok((result, ep.map.into_mirror()))
}

/// One episode of the policy `spec` names from the scene's start pose
/// `start` (noisy depth for `*` labels), labelled with the spec's label;
/// `observer` (if any) sees every frame. Returns the result and the final map.
pub fn run_spec(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    cfg: &EpisodeConfig,
    observer: Option<&mut dyn EpisodeObserver>,
) -> Result<(EpisodeResult, CpuVoxelMap)> {
    let mut cfg = cfg.clone();
    if spec.noisy && cfg.noise.is_none() {
        cfg.noise = Some(DepthNoise::default());
    }
    if spec.align_depth && cfg.depth_align.is_none() {
        cfg.depth_align = Some(DepthAlignConfig::default());
    }
    if spec.carve {
        cfg.map = cfg.map.carving();
    }
    let mut policy = make_policy(spec, model, &cfg.policies)?;
    let (mut result, map) = run_episode(
        ctx,
        scene,
        Start::Listed(start),
        &cfg,
        policy.as_mut(),
        observer,
    )?;
    // What ran, not only what the label asked for: a `--policy-config`
    // that switches on an option names it here (`scage` → `scage+blend`).
    result.policy = crate::policy::registry::effective_label(spec, &cfg.policies);
    Ok((result, map))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chamfer_is_due_at_quarters_and_the_end_or_every_n() {
        let due: Vec<u32> = (1..=150).filter(|&s| chamfer_due(s, 150, None)).collect();
        assert_eq!(due, vec![38, 75, 113, 150]);
        let due: Vec<u32> = (1..=60).filter(|&s| chamfer_due(s, 60, Some(25))).collect();
        assert_eq!(due, vec![25, 50, 60]);
        assert_eq!((1..=2).filter(|&s| chamfer_due(s, 2, None)).count(), 2);
    }
}
