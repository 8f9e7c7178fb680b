//! Exploration policies behind one small trait: SCAGE (scene anomalies),
//! classic frontier exploration (Yamauchi 1997) and NBVP (receding-horizon
//! next-best-view, Bircher et al. 2016). FrontierNet needs its trained 2D
//! network, which is not available offline, so it is not included.
//!
//! A policy sees only a [`PlanContext`]: the robot's map through the
//! read-only [`MapView`], an information-gain oracle over that map, the
//! clearance grid, the robot's own pose and limits, and a seed. It cannot
//! name the simulator (`sim`: scene, renderer, ground truth); the module
//! order that keeps it so is checked by `tests/architecture.rs`.

pub mod clock;
pub mod frontier;
pub mod nbvp;
pub mod registry;
pub mod scage;

use std::path::Path;

use glam::{Mat4, Vec3};

use crate::error::Result;
use crate::geom::Aabb;
use crate::map::MapView;
use crate::map::info_gain::Gain;
use crate::plan::clearance::ClearanceGrid;
use crate::sensor::camera::{Intrinsics, Pose};

pub use clock::{Stage, StageClock, StageTimes};
pub use registry::{PolicyKind, PolicySpec};

/// Where to go next: the final view and the path there (robot position first).
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    pub pose: Pose,
    pub path: Vec<Vec3>,
    /// Turn a full circle on arrival (frontier exploration).
    pub look_around: bool,
    /// What the policy weighed to choose it (for `episode.gif`).
    pub overlay: PlanOverlay,
}

/// What a policy looked at when it chose a target, drawn in `episode.gif`;
/// world frame, metres. Nothing here feeds back into planning.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanOverlay {
    /// SCAGE: the anomaly clusters (anchor, radius) at the threshold used.
    pub clusters: Vec<(Vec3, f32)>,
    /// SCAGE: validated candidate view positions; frontier: frontier
    /// cluster centroids.
    pub candidates: Vec<Vec3>,
    /// NBVP: the best branch of the tree (positions from the robot on);
    /// frontier: the chosen frontier's centroid.
    pub branch: Vec<Vec3>,
    /// SCAGE: every valid candidate view, best utility first (what
    /// `scage next-view` prints).
    pub ranked: Vec<RankedView>,
}

/// A candidate view as SCAGE ranked it; world frame, metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RankedView {
    /// The view (position, yaw about +Z, pitch; radians).
    pub pose: Pose,
    /// The anomaly cluster's anchor a_k the view looks at.
    pub anchor: Vec3,
    /// Mean anomaly score s̄_k of the cluster, in [0, 1].
    pub mean_score: f32,
    /// P̃ points in the cluster.
    pub cluster_points: usize,
    /// Information gain g: unknown volume the view would observe, m³.
    pub gain_m3: f64,
    /// Straight-line distance from the robot's position, metres.
    pub distance_m: f32,
    /// The utility the ranking used (paper: g·s̄ / max(d, ε)).
    pub utility: f64,
    /// Whether RRT* found a path to it: `None` when not tried (only the best
    /// few are tried, in order, until one is reachable).
    pub path_found: Option<bool>,
}

/// Information gain of candidate camera poses over the robot's current map
/// (the GPU kernel in an episode, its CPU twin in unit tests).
pub trait GainOracle {
    /// Gains of `world_from_camera` poses, rays on the pinhole grid `grid`.
    fn gains(&mut self, world_from_camera: &[Mat4], grid: &Intrinsics) -> Result<Vec<Gain>>;
}

/// What the robot knows of itself, in the world frame (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotLimits {
    /// Collision radius against non-free voxels.
    pub radius_m: f32,
    /// Lowest and highest allowed camera height (absolute z).
    pub height_band_m: (f32, f32),
}

/// What a policy is given when asked for a target, and nothing more.
pub struct PlanContext<'p> {
    /// The robot's map (occupancy and P̃), read-only.
    pub map: &'p dyn MapView,
    /// Information gain over `map`.
    pub gain: &'p mut dyn GainOracle,
    /// Known-free clearance of `map`.
    pub clearance: &'p ClearanceGrid,
    /// The robot's current camera pose.
    pub robot: Pose,
    pub limits: RobotLimits,
    /// The depth camera's intrinsics (FOV and range for view and gain grids).
    pub sensor: Intrinsics,
    /// The box the robot was told to explore (the user's declared box; for a
    /// simulated scene the episode declares the scene's explorable bounds, as
    /// an operator would tell a robot the extent of a building).
    pub explore_box: Aabb,
    /// Seed of this iteration's random choices.
    pub seed: u64,
    /// 1-based iteration number of the episode.
    pub iteration: u32,
    /// Stage timing: a policy marks where its stages end.
    pub clock: &'p mut StageClock,
    /// Where a policy may write per-iteration diagnostics (`--dump-anomalies`).
    pub dump_dir: Option<&'p Path>,
}

impl PlanContext<'_> {
    /// The floor height: the bottom of the declared exploration box. Views
    /// below it are not considered.
    pub fn floor_z(&self) -> f32 {
        self.explore_box.min.z
    }

    /// Where planners may sample positions: the clearance grid's extent
    /// within the robot's height band.
    pub fn sampling_bounds(&self) -> Aabb {
        let grid = self.clearance;
        let s = grid.voxel_m;
        let lo = grid.origin.as_vec3() * s;
        let hi = (grid.origin + grid.dims).as_vec3() * s;
        let (band_lo, band_hi) = self.limits.height_band_m;
        Aabb::new(
            Vec3::new(lo.x, lo.y, band_lo),
            Vec3::new(hi.x, hi.y, band_hi.max(band_lo)),
        )
    }
}

/// An exploration policy.
pub trait Policy {
    fn name(&self) -> &str;
    /// The settings this policy runs with (written into `metrics.json`).
    fn config_json(&self) -> serde_json::Value;
    /// The next target, or `None` when there is nothing worth going to.
    fn next_target(&mut self, ctx: &mut PlanContext) -> Result<Option<Target>>;
    /// Counters of the episode so far (written into `metrics.json` as
    /// `policy_stats`; SCAGE: Δ-Net chunks run and reused).
    fn stats_json(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}
