//! The robot's side of one planning iteration, shared by the episode loop
//! and by `scage next-view` on a real log: the clearance grid of the map,
//! the GPU information-gain oracle and the [`PlanContext`] a policy sees.

use std::path::Path;

use glam::{Vec3, Vec4};

use crate::error::Result;
use crate::geom::{Aabb, sphere_directions};
use crate::gpu::GpuContext;
use crate::map::RobotMap;
use crate::map::info_gain::Gain;
use crate::plan::clearance::ClearanceGrid;
use crate::policy::{GainOracle, PlanContext, Policy, RobotLimits, Stage, StageClock, Target};
use crate::sensor::back_project::RAY_FREE;
use crate::sensor::camera::{Intrinsics, Pose};

/// What the robot knows of itself and its task when it plans.
#[derive(Clone, Copy, Debug)]
pub struct PlanInputs<'p> {
    pub robot: Pose,
    pub limits: RobotLimits,
    pub sensor: Intrinsics,
    /// The box the robot was told to explore; the clearance grid stays in it.
    pub explore_box: Aabb,
    /// Margin of the clearance grid around the known map, metres.
    pub clearance_margin_m: f32,
    pub seed: u64,
    /// 1-based planning iteration.
    pub iteration: u32,
    pub dump_dir: Option<&'p Path>,
}

/// Asks `policy` for a target on `map` (its CPU mirror is what the policy
/// reads; gains come from the GPU kernel over the GPU map, or from its twin
/// over the CPU twin).
pub fn plan_on_map(
    ctx: &GpuContext,
    map: &RobotMap,
    policy: &mut dyn Policy,
    inputs: &PlanInputs,
    clock: &mut StageClock,
) -> Result<Option<Target>> {
    clock.restart();
    let clearance = ClearanceGrid::build(
        map.mirror(),
        inputs.clearance_margin_m,
        Some(&inputs.explore_box),
    );
    clock.lap(Stage::Planning);
    let mut gain = MapGain { ctx, map };
    let mut plan_ctx = PlanContext {
        map: map.mirror(),
        gain: &mut gain,
        clearance: &clearance,
        robot: inputs.robot,
        limits: inputs.limits,
        sensor: inputs.sensor,
        explore_box: inputs.explore_box,
        seed: inputs.seed,
        iteration: inputs.iteration,
        clock,
        dump_dir: inputs.dump_dir,
    };
    policy.next_target(&mut plan_ctx)
}

/// Free-to-range ray ends on a sphere of `radius_m` around `center`: the
/// robot's own body, integrated as observed free (a robot knows the space it
/// stands in is free; the camera never sees right above and below itself,
/// so without this no plan could start).
pub fn body_free_ray_ends(center: Vec3, radius_m: f32) -> Vec<Vec4> {
    sphere_directions(2048)
        .into_iter()
        .map(|d| (center + d * radius_m).extend(RAY_FREE))
        .collect()
}

/// Information gain over the robot's map: the GPU kernel, or its CPU twin
/// where the twin holds the map.
struct MapGain<'e> {
    ctx: &'e GpuContext,
    map: &'e RobotMap,
}

impl GainOracle for MapGain<'_> {
    fn gains(&mut self, world_from_camera: &[glam::Mat4], grid: &Intrinsics) -> Result<Vec<Gain>> {
        self.map.gains(self.ctx, world_from_camera, grid)
    }
}
