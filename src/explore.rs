//! explore: one episode, the paper's loop. Per iteration the policy picks a
//! target (a view and a path through known-free space); the robot executes
//! the path in increments of at most 0.3 m / 0.3 rad, capturing one frame per
//! step: render depth → (noise) → back-project → integrate → metrics. The
//! episode ends at the step budget or after `max_idle` iterations without a
//! valid target.

use std::path::PathBuf;
use std::time::Instant;

use glam::Vec3;
use rand::{Rng, SeedableRng};

use crate::error::{Error, Result};
use crate::eval::ground_truth::GroundTruth;
use crate::eval::metrics::{CoverageTracker, SurfaceMetrics, surface_metrics};
use crate::gpu::GpuContext;
use crate::map::info_gain::InfoGain;
use crate::map::{GpuVoxelMap, MapConfig, MapQuery};
use crate::plan::clearance::ClearanceGrid;
use crate::policy::{PlanInput, Policy, Target};
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::scene::mesh::Aabb;
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sensor::depth::DepthRenderer;
use crate::sensor::noise::{DepthNoise, apply_depth_noise};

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
    pub intrinsics: Intrinsics,
    pub map: MapConfig,
    pub robot: RobotConfig,
    /// Stop after this many consecutive iterations without a target.
    pub max_idle: u32,
    /// Compute Chamfer every this many steps (and at the end).
    pub chamfer_every: u32,
    /// Optional folder for per-iteration dumps (anomaly maps).
    pub dump_dir: Option<PathBuf>,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            step_budget: None,
            seed: 0,
            noise: None,
            intrinsics: Intrinsics::default(),
            map: MapConfig::default(),
            robot: RobotConfig::default(),
            max_idle: 3,
            chamfer_every: 25,
            dump_dir: None,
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
}

/// Seconds spent per stage.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    pub render: f64,
    pub integrate: f64,
    pub anomaly: f64,
    pub views: f64,
    pub gain: f64,
    pub planning: f64,
    pub metrics: f64,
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
    pub coverage: f64,
    pub surface: SurfaceMetrics,
    pub path_length_m: f32,
    pub stop_reason: String,
    pub seconds: f64,
    pub steps_per_s: f64,
    pub timing: StageTimes,
    #[serde(skip)]
    pub records: Vec<StepRecord>,
}

/// The simulated world and the robot's state during an episode.
pub struct World<'a> {
    pub ctx: &'a GpuContext,
    pub scene: &'a Scene,
    pub cfg: &'a EpisodeConfig,
    pub renderer: DepthRenderer,
    pub map: GpuVoxelMap,
    pub info_gain: InfoGain,
    pub gt: GroundTruth,
    coverage: CoverageTracker,
    pub robot: Pose,
    pub records: Vec<StepRecord>,
    pub timing: StageTimes,
    pub path_length_m: f32,
    pub budget: u32,
    /// Lowest and highest allowed camera height, metres.
    pub band: (f32, f32),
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

impl<'a> World<'a> {
    pub fn new(
        ctx: &'a GpuContext,
        scene: &'a Scene,
        cfg: &'a EpisodeConfig,
        start: Pose,
    ) -> Result<Self> {
        let bvh = FlatBvh::build(&scene.mesh)?;
        check_start(scene, &bvh, &start, &cfg.robot)?;
        cfg.map.check_range(cfg.intrinsics.max_depth_m)?;
        let gt = GroundTruth::build(scene, cfg.map.voxel_size_m, cfg.seed)?;
        let floor = scene.explore_bounds.min.z;
        Ok(Self {
            ctx,
            scene,
            cfg,
            renderer: DepthRenderer::new(ctx, &bvh)?,
            map: GpuVoxelMap::new(ctx, cfg.map)?,
            info_gain: InfoGain::new(ctx)?,
            coverage: CoverageTracker::new(&gt),
            gt,
            robot: start,
            records: Vec::new(),
            timing: StageTimes::default(),
            path_length_m: 0.0,
            budget: cfg.step_budget.unwrap_or(scene.step_budget).max(1),
            band: (
                floor + cfg.robot.height_band_m.0,
                floor + cfg.robot.height_band_m.1,
            ),
        })
    }

    pub fn steps(&self) -> u32 {
        self.records.len() as u32
    }

    pub fn budget_left(&self) -> bool {
        self.steps() < self.budget
    }

    /// Captures one frame at the robot's pose and integrates it.
    pub fn capture(&mut self) -> Result<()> {
        let t = Instant::now();
        let mut frames = self.renderer.render(
            self.ctx,
            &self.cfg.intrinsics,
            &[self.robot.world_from_camera()],
        )?;
        if let Some(n) = &self.cfg.noise {
            frames[0] = apply_depth_noise(&frames[0], n, self.cfg.seed, self.steps() as u64)?;
        }
        self.timing.render += t.elapsed().as_secs_f64();
        let t = Instant::now();
        self.map.integrate_frames(self.ctx, &frames, true)?;
        self.timing.integrate += t.elapsed().as_secs_f64();
        let t = Instant::now();
        self.coverage
            .update(&self.gt, &self.map.mirror, &self.map.last_touched);
        let step = self.steps() + 1;
        let chamfer_e3 = (step.is_multiple_of(self.cfg.chamfer_every) || step == self.budget)
            .then(|| self.surface().chamfer_e3);
        self.records.push(StepRecord {
            step,
            position: self.robot.position,
            yaw_rad: self.robot.yaw_rad,
            pitch_rad: self.robot.pitch_rad,
            coverage: self.coverage.coverage(&self.gt),
            chamfer_e3,
            path_length_m: self.path_length_m,
        });
        self.timing.metrics += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Marks the robot's own body (a sphere of the collision radius plus two
    /// voxels) as observed free, as a robot knows the space it stands in is
    /// free: the camera never sees the voxels right above and below it, so
    /// without this no plan could start. Integrated as free-to-range rays from
    /// the robot's position, through the same map update as depth frames.
    pub fn clear_body(&mut self) -> Result<()> {
        let t = Instant::now();
        let radius = self.cfg.robot.radius_m + 2.0 * self.cfg.map.voxel_size_m;
        let n = 2048usize;
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        let o = self.robot.position;
        let ends: Vec<glam::Vec4> = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f32;
                (o + Vec3::new(r * phi.cos(), r * phi.sin(), z) * radius)
                    .extend(crate::sensor::back_project::RAY_FREE)
            })
            .collect();
        self.map.integrate_ray_ends(self.ctx, &ends, &[o])?;
        self.timing.integrate += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Surface metrics of the current reconstruction.
    pub fn surface(&self) -> SurfaceMetrics {
        let rec: Vec<Vec3> = self
            .map
            .mirror
            .surface_points()
            .iter()
            .map(|p| p.position)
            .collect();
        surface_metrics(&rec, &self.gt.surface_points)
    }

    pub fn coverage(&self) -> f64 {
        self.coverage.coverage(&self.gt)
    }

    /// The clearance grid of the current map (within the explore bounds).
    pub fn clearance(&self) -> ClearanceGrid {
        ClearanceGrid::build(&self.map.mirror, 0.3, Some(&self.scene.explore_bounds))
    }

    /// Where planners may sample positions: the map's extent within the height band.
    pub fn sampling_bounds(&self, grid: &ClearanceGrid) -> Aabb {
        let s = grid.voxel_m;
        let lo = grid.origin.as_vec3() * s;
        let hi = (grid.origin + grid.dims).as_vec3() * s;
        Aabb::new(
            Vec3::new(lo.x, lo.y, self.band.0),
            Vec3::new(hi.x, hi.y, self.band.1.max(self.band.0)),
        )
    }

    /// Turns toward (yaw, pitch) by at most the robot's turn rate, capturing a frame per step.
    pub fn turn_to(&mut self, yaw: f32, pitch: f32) -> Result<()> {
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
    pub fn follow(&mut self, target: &Target) -> Result<bool> {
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
                let free = self
                    .map
                    .mirror
                    .is_free(&MapQuery::SphereFree {
                        center: next,
                        radius_m: r,
                    })
                    .unwrap_or(false);
                if !free {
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

/// Runs one episode of `policy` from `start` (an index into the scene's start poses).
pub fn run_episode(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    cfg: &EpisodeConfig,
    policy: &mut dyn Policy,
) -> Result<EpisodeResult> {
    Ok(run_episode_with_map(ctx, scene, start, cfg, policy)?.0)
}

/// Like [`run_episode`], also returning the final map.
pub fn run_episode_with_map(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    cfg: &EpisodeConfig,
    policy: &mut dyn Policy,
) -> Result<(EpisodeResult, crate::map::CpuVoxelMap)> {
    // A mesh file without listed start poses starts at its default pose.
    if scene.start_poses.is_empty() && start == 0 {
        return run_episode_from(ctx, scene, scene.default_pose(), start, cfg, policy);
    }
    let pose = *scene.start_poses.get(start).ok_or_else(|| {
        Error::invalid(
            "--start",
            format!(
                "{start}; {} has {} start poses",
                scene.name,
                scene.start_poses.len()
            ),
        )
    })?;
    run_episode_from(ctx, scene, pose, start, cfg, policy)
}

/// Runs one episode from an explicit start pose; returns the result and the final map.
pub fn run_episode_from(
    ctx: &GpuContext,
    scene: &Scene,
    pose: Pose,
    start: usize,
    cfg: &EpisodeConfig,
    policy: &mut dyn Policy,
) -> Result<(EpisodeResult, crate::map::CpuVoxelMap)> {
    let t0 = Instant::now();
    let mut world = World::new(ctx, scene, cfg, pose)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xe9_1502);
    // Every policy starts the same way: its body known free, a frame, then a full turn.
    world.clear_body()?;
    world.capture()?;
    let turn = std::f32::consts::TAU / (std::f32::consts::TAU / cfg.robot.max_turn_rad).ceil();
    let start_yaw = world.robot.yaw_rad;
    for i in 1..(std::f32::consts::TAU / turn).round() as usize {
        if !world.budget_left() {
            break;
        }
        world.robot.yaw_rad = wrap_angle(start_yaw + turn * i as f32);
        world.capture()?;
    }
    let bar = crate::jobs::progress(world.budget as u64, policy.name());
    let mut idle = 0;
    let mut iterations = 0;
    let mut stop_reason = "step budget".to_string();
    while world.budget_left() {
        iterations += 1;
        bar.set_position(world.steps() as u64);
        bar.set_message(format!(
            "{} {:.0}%",
            policy.name(),
            100.0 * world.coverage()
        ));
        let grid = {
            let t = Instant::now();
            let g = world.clearance();
            world.timing.planning += t.elapsed().as_secs_f64();
            g
        };
        let seed = rng.random::<u64>();
        let target = {
            let mut input = PlanInput {
                world: &mut world,
                grid: &grid,
                seed,
                iteration: iterations,
            };
            policy.next_target(&mut input)?
        };
        match target {
            Some(t) => {
                idle = 0;
                world.follow(&t)?;
            }
            None => {
                idle += 1;
                if idle >= cfg.max_idle {
                    stop_reason = format!("no valid target for {idle} iterations");
                    break;
                }
                // Look somewhere else before asking again.
                let yaw = world.robot.yaw_rad + 1.5;
                world.turn_to(yaw, 0.0)?;
            }
        }
    }
    bar.finish_and_clear();
    let t = Instant::now();
    let surface = world.surface();
    world.timing.metrics += t.elapsed().as_secs_f64();
    if let Some(last) = world.records.last_mut() {
        last.chamfer_e3 = Some(surface.chamfer_e3);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let result = EpisodeResult {
        scene: scene.name.clone(),
        policy: policy.name().to_string(),
        start,
        seed: cfg.seed,
        steps: world.steps(),
        step_budget: world.budget,
        iterations,
        coverage: world.coverage(),
        surface,
        path_length_m: world.path_length_m,
        stop_reason,
        seconds,
        steps_per_s: world.steps() as f64 / seconds,
        timing: world.timing,
        records: world.records,
    };
    Ok((result, world.map.mirror))
}
