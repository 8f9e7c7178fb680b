//! NBVP, receding-horizon next-best-view (Bircher et al. 2016): grow an RRT
//! of camera poses (random yaw) in known-free space from the robot; each node
//! gains `G(n)` = unknown volume visible in its frustum within `gain_range_m`
//! (the info-gain kernel, all new nodes in one dispatch); branch gain
//! accumulates `Gain(n) = Gain(parent) + G(n)·exp(−λ·d(n))` with d the path
//! length from the root. Execute the first edge of the best branch and keep
//! the rest of that branch to seed the next tree; stop when no node gains.

use glam::Vec3;
use rand::{Rng, SeedableRng};

use super::{PlanContext, Policy, Stage, Target};
use crate::error::Result;
use crate::sensor::camera::{Intrinsics, Pose};

/// NBVP settings (defaults close to the paper's).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NbvpConfig {
    /// Tree nodes per iteration.
    pub nodes: usize,
    pub max_edge_m: f32,
    pub lambda: f32,
    pub gain_range_m: f32,
    pub gain_grid: u32,
    /// Below this best-branch gain (m³) the policy reports nothing to do.
    pub min_gain_m3: f64,
}

impl Default for NbvpConfig {
    fn default() -> Self {
        Self {
            nodes: 40,
            max_edge_m: 1.0,
            lambda: 0.5,
            gain_range_m: 3.0,
            gain_grid: 24,
            min_gain_m3: 0.05,
        }
    }
}

struct Node {
    pose: Pose,
    parent: Option<usize>,
    dist: f32,
    gain: f64,
}

pub struct NbvpPolicy {
    pub cfg: NbvpConfig,
    /// Remaining poses of the last best branch (after its first edge).
    kept: Vec<Pose>,
}

impl NbvpPolicy {
    pub fn new(cfg: NbvpConfig) -> Self {
        Self {
            cfg,
            kept: Vec::new(),
        }
    }
}

impl Policy for NbvpPolicy {
    fn name(&self) -> &str {
        "nbvp"
    }

    fn config_json(&self) -> serde_json::Value {
        serde_json::to_value(self.cfg).expect("policy configs serialise")
    }

    fn next_target(&mut self, ctx: &mut PlanContext) -> Result<Option<Target>> {
        ctx.clock.restart();
        let grid = ctx.clearance;
        let r = ctx.limits.radius_m;
        let bounds = ctx.sampling_bounds();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ctx.seed);
        let mut nodes = vec![Node {
            pose: ctx.robot,
            parent: None,
            dist: 0.0,
            gain: 0.0,
        }];
        // Seed with the kept branch when it is still safe.
        for p in std::mem::take(&mut self.kept) {
            let last = nodes.len() - 1;
            if grid.segment_safe(nodes[last].pose.position, p.position, r) {
                let dist = nodes[last].dist + nodes[last].pose.position.distance(p.position);
                nodes.push(Node {
                    pose: p,
                    parent: Some(last),
                    dist,
                    gain: 0.0,
                });
            } else {
                break;
            }
        }
        let mut tries = 0;
        while nodes.len() < self.cfg.nodes + 1 && tries < 20 * self.cfg.nodes {
            tries += 1;
            let s = Vec3::new(
                rng.random_range(bounds.min.x..=bounds.max.x),
                rng.random_range(bounds.min.y..=bounds.max.y),
                rng.random_range(bounds.min.z..=bounds.max.z),
            );
            let near = (0..nodes.len())
                .min_by(|&a, &b| {
                    nodes[a]
                        .pose
                        .position
                        .distance(s)
                        .total_cmp(&nodes[b].pose.position.distance(s))
                })
                .expect("the tree has its root");
            let from = nodes[near].pose.position;
            let d = s - from;
            let len = d.length();
            if len < 1e-3 {
                continue;
            }
            let p = if len > self.cfg.max_edge_m {
                from + d / len * self.cfg.max_edge_m
            } else {
                s
            };
            if !grid.segment_safe(from, p, r) {
                continue;
            }
            let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            nodes.push(Node {
                pose: Pose::new(p, yaw, 0.0),
                parent: Some(near),
                dist: nodes[near].dist + from.distance(p),
                gain: 0.0,
            });
        }
        ctx.clock.lap(Stage::Planning);
        if nodes.len() < 2 {
            return Ok(None);
        }
        let k = ctx.sensor;
        let grid_k = Intrinsics::from_fov(
            self.cfg.gain_grid,
            self.cfg.gain_grid,
            k.hfov_rad(),
            self.cfg.gain_range_m.min(k.max_depth_m),
        );
        let poses: Vec<_> = nodes[1..]
            .iter()
            .map(|n| n.pose.world_from_camera())
            .collect();
        let gains = ctx.gain.gains(&poses, &grid_k)?;
        ctx.clock.lap(Stage::Gain);
        // Nodes are appended after their parents, so one forward pass accumulates.
        for i in 1..nodes.len() {
            let parent = nodes[i].parent.expect("non-root");
            nodes[i].gain = nodes[parent].gain
                + gains[i - 1].volume_m3 * (-(self.cfg.lambda * nodes[i].dist) as f64).exp();
        }
        let best = (1..nodes.len())
            .max_by(|&a, &b| nodes[a].gain.total_cmp(&nodes[b].gain))
            .expect("at least one node beside the root");
        if nodes[best].gain < self.cfg.min_gain_m3 {
            return Ok(None);
        }
        let mut branch = vec![best];
        while let Some(p) = nodes[*branch.last().unwrap()].parent {
            if p == 0 {
                break;
            }
            branch.push(p);
        }
        branch.reverse();
        let first = nodes[branch[0]].pose;
        self.kept = branch[1..].iter().map(|&i| nodes[i].pose).collect();
        Ok(Some(Target {
            pose: first,
            path: vec![ctx.robot.position, first.position],
            look_around: false,
            overlay: super::PlanOverlay {
                branch: std::iter::once(ctx.robot.position)
                    .chain(branch.iter().map(|&i| nodes[i].pose.position))
                    .collect(),
                ..Default::default()
            },
        }))
    }
}
