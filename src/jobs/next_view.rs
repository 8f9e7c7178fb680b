//! `scage next-view --frames`: one planning iteration on the map built from
//! a real sensor log, what a robot stack calls between moves. The map, P̃,
//! Δ-Net and the policies are the exploration code; the robot is where the
//! log's last integrated frame was.
//!
//! Writes the map outputs of `scage map --frames`, `next_view.json` (this
//! summary) and `next_view.png` (the top-down map, the log's trajectory, the
//! camera, the anomaly clusters, every candidate view and the chosen one).

use glam::Vec3;
use serde::Serialize;

use super::log_map::{LogMapJob, LogMapSummary, map_log, observed_bounds, selected};
use super::topdown::{MAP_LEGEND, PLAN_LEGEND, TopDown, scale_for};
use crate::episode::RobotConfig;
use crate::episode::planning::{PlanInputs, body_free_ray_ends, plan_on_map};
use crate::error::{Error, Result};
use crate::export::write_atomic;
use crate::geom::Aabb;
use crate::gpu::GpuContext;
use crate::logs::FrameSource;
use crate::policy::registry::{LoadedModel, PolicyConfigs, PolicySpec, make_policy};
use crate::policy::{RankedView, RobotLimits, StageClock};
use crate::sensor::camera::Pose;

/// Options of `scage next-view`.
#[derive(Clone, Debug)]
pub struct NextViewJob {
    pub log: LogMapJob,
    pub policy: PolicySpec,
    pub configs: PolicyConfigs,
    pub robot: RobotConfig,
    /// Margin of the clearance grid around the known map, metres.
    pub clearance_margin_m: f32,
    /// The box to explore; `None`: the observed part of the map.
    pub explore_box: Option<Aabb>,
    /// Heights views may take, absolute z in metres; `None`: the heights the
    /// log's camera was carried at, widened by 0.3 m each way.
    pub height_band_m: Option<(f32, f32)>,
    pub seed: u64,
}

/// The chosen view and the path to it.
#[derive(Debug, Serialize)]
pub struct ChosenView {
    pub pose: Pose,
    /// Collision-free path through known-free space, robot position first, metres.
    pub path: Vec<Vec3>,
    pub path_length_m: f32,
}

/// `next_view.json`.
#[derive(Debug, Serialize)]
pub struct NextViewSummary {
    pub policy: String,
    /// The robot: the pose of the last integrated frame (no roll).
    pub robot: Pose,
    pub explore_box_min: [f32; 3],
    pub explore_box_max: [f32; 3],
    pub height_band_m: (f32, f32),
    /// `None`: the policy found no valid, reachable view.
    pub chosen: Option<ChosenView>,
    /// SCAGE: every valid candidate, best utility first (empty for the
    /// frontier and NBVP policies, whose choice is in `chosen`).
    pub ranked: Vec<RankedView>,
    /// SCAGE: anomaly clusters (anchor, radius in metres) at the threshold used.
    pub clusters: Vec<(Vec3, f32)>,
    /// NBVP: the best branch of its tree; frontier: the chosen frontier's centroid.
    pub branch: Vec<Vec3>,
    /// The policy's own counters (SCAGE: its planning funnel).
    pub policy_stats: serde_json::Value,
    pub map: LogMapSummary,
}

/// Maps `source`, then asks the policy for the next view.
pub fn next_view(
    ctx: &GpuContext,
    source: &dyn FrameSource,
    model: Option<&LoadedModel>,
    job: &NextViewJob,
) -> Result<NextViewSummary> {
    let last = *selected(source, &job.log).last().ok_or_else(|| {
        Error::invalid("--frames", format!("{} has no frames", source.describe()))
    })?;
    let (mut map, map_summary) = map_log(ctx, source, &job.log)?;
    let last_frame = source.frame(last)?;
    let m = last_frame.world_from_sensor();
    let position = m.w_axis.truncate();
    let robot = Pose::looking_at(position, position + m.z_axis.truncate());
    let radius = job.robot.radius_m + 2.0 * job.log.map.voxel_size_m;
    map.integrate_ray_ends(ctx, &body_free_ray_ends(position, radius), &[position])?;
    // The log's map is the GPU map (`scage map` builds it); planning reads it as the robot's.
    let map = crate::map::RobotMap::gpu(ctx, map)?;

    let explore_box = match job.explore_box {
        Some(b) => b,
        None => observed_bounds(map.mirror()).ok_or_else(|| {
            Error::invalid(
                "--frames",
                format!("{}: nothing observed", source.describe()),
            )
        })?,
    };
    let heights = map_summary.camera_positions_m.iter().map(|p| p[2]);
    let band = job.height_band_m.unwrap_or_else(|| {
        let (lo, hi) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), z| {
            (lo.min(z), hi.max(z))
        });
        (lo - 0.3, hi + 0.3)
    });
    let mut policy = make_policy(&job.policy, model, &job.configs)?;
    let inputs = PlanInputs {
        robot,
        limits: RobotLimits {
            radius_m: job.robot.radius_m,
            height_band_m: band,
        },
        sensor: last_frame.view_intrinsics(),
        explore_box,
        clearance_margin_m: job.clearance_margin_m,
        seed: job.seed,
        iteration: 1,
        dump_dir: None,
    };
    let mut clock = StageClock::default();
    let target = plan_on_map(ctx, &map, policy.as_mut(), &inputs, &mut clock)?;

    let mut img = TopDown::of_map(
        map.mirror(),
        &explore_box,
        scale_for(&explore_box, job.log.map.voxel_size_m, 900),
    );
    let positions: Vec<Vec3> = map_summary
        .camera_positions_m
        .iter()
        .map(|p| Vec3::from_array(*p))
        .collect();
    img.draw_positions(&positions);
    img.draw_frustum(&robot, &last_frame.view_intrinsics());
    if let Some(t) = &target {
        img.draw_plan(t);
    }
    let mut legend: Vec<([u8; 3], &str)> = MAP_LEGEND.to_vec();
    legend.extend(PLAN_LEGEND);
    let caption = match &target {
        Some(_) => format!("{}: next view", job.policy.label()),
        None => format!("{}: no valid reachable view", job.policy.label()),
    };
    img.draw_legend(&legend, Some(&caption));
    crate::export::write_rgb_png(
        &job.log.out_dir.join("next_view.png"),
        img.width,
        img.height,
        &img.rgb,
    )?;

    let (chosen, overlay) = match target {
        Some(t) => {
            let length = t.path.windows(2).map(|w| w[0].distance(w[1])).sum();
            (
                Some(ChosenView {
                    pose: t.pose,
                    path: t.path,
                    path_length_m: length,
                }),
                t.overlay,
            )
        }
        None => (None, Default::default()),
    };
    let summary = NextViewSummary {
        policy: job.policy.label(),
        robot,
        explore_box_min: explore_box.min.to_array(),
        explore_box_max: explore_box.max.to_array(),
        height_band_m: band,
        chosen,
        ranked: overlay.ranked,
        clusters: overlay.clusters,
        branch: overlay.branch,
        policy_stats: policy.stats_json(),
        map: map_summary,
    };
    write_atomic(
        &job.log.out_dir.join("next_view.json"),
        &serde_json::to_vec_pretty(&summary).expect("serialisable"),
    )?;
    Ok(summary)
}
