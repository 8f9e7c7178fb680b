//! path: seeded RRT* from the robot to a goal through known-free space with
//! the robot's radius (clearance grid), with rewiring inside a radius, a goal
//! bias, an iteration budget (never a wall-clock one, so the same seed gives
//! the same path on any machine), and greedy path shortcutting. Neighbour
//! queries use kiddo's k-d tree.

use glam::Vec3;
use kiddo::{MutableKdTree, SquaredEuclidean};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::clearance::ClearanceGrid;
use crate::geom::Aabb;

/// RRT* settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RrtConfig {
    pub max_iterations: usize,
    /// Longest tree edge, metres.
    pub step_m: f32,
    /// Chance a sample is the goal.
    pub goal_bias: f64,
    /// Rewiring neighbourhood, metres.
    pub rewire_radius_m: f32,
    /// The goal counts as reached within this distance.
    pub goal_tolerance_m: f32,
    /// Keep iterating this many times after the first solution to improve it.
    pub refine_iterations: usize,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            max_iterations: 4000,
            step_m: 0.5,
            goal_bias: 0.1,
            rewire_radius_m: 1.0,
            goal_tolerance_m: 0.15,
            refine_iterations: 300,
        }
    }
}

struct Node {
    p: Vec3,
    parent: usize,
    cost: f32,
}

/// A collision-free path (start … goal) or `None` when no path was found
/// within the budgets. `bounds` limits where samples are drawn.
pub fn plan_path(
    start: Vec3,
    goal: Vec3,
    grid: &ClearanceGrid,
    radius: f32,
    bounds: &Aabb,
    cfg: &RrtConfig,
    seed: u64,
) -> Option<Vec<Vec3>> {
    if !grid.is_safe(goal, radius) {
        return None;
    }
    if grid.segment_safe(start, goal, radius) {
        return Some(vec![start, goal]);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut nodes = vec![Node {
        p: start,
        parent: 0,
        cost: 0.0,
    }];
    let mut tree: MutableKdTree<f32, 3> = MutableKdTree::default();
    tree.add(&start.to_array(), 0).ok()?;
    let mut best: Option<(usize, f32)> = None;
    let mut since_solution = 0;
    for _ in 0..cfg.max_iterations {
        if best.is_some() && since_solution > cfg.refine_iterations {
            break;
        }
        if best.is_some() {
            since_solution += 1;
        }
        let sample = if rng.random_bool(cfg.goal_bias) {
            goal
        } else {
            Vec3::new(
                rng.random_range(bounds.min.x..=bounds.max.x),
                rng.random_range(bounds.min.y..=bounds.max.y),
                rng.random_range(bounds.min.z..=bounds.max.z),
            )
        };
        let nearest = tree
            .query(&sample.to_array())
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute()
            .item as usize;
        let from = nodes[nearest].p;
        let dir = sample - from;
        let len = dir.length();
        if len < 1e-4 {
            continue;
        }
        let new = if len > cfg.step_m {
            from + dir / len * cfg.step_m
        } else {
            sample
        };
        if !grid.segment_safe(from, new, radius) {
            continue;
        }
        // Choose the cheapest safe parent among the neighbours.
        let near: Vec<usize> = tree
            .query(&new.to_array())
            .within::<SquaredEuclidean<f32>>(cfg.rewire_radius_m * cfg.rewire_radius_m)
            .execute()
            .into_iter()
            .map(|r| r.item as usize)
            .collect();
        let mut parent = nearest;
        let mut cost = nodes[nearest].cost + from.distance(new);
        for &n in &near {
            let c = nodes[n].cost + nodes[n].p.distance(new);
            if c < cost && grid.segment_safe(nodes[n].p, new, radius) {
                parent = n;
                cost = c;
            }
        }
        let id = nodes.len();
        nodes.push(Node {
            p: new,
            parent,
            cost,
        });
        tree.add(&new.to_array(), id as u32).ok()?;
        // Rewire neighbours through the new node when cheaper.
        for &n in &near {
            let c = cost + new.distance(nodes[n].p);
            if c + 1e-4 < nodes[n].cost && grid.segment_safe(new, nodes[n].p, radius) {
                nodes[n].parent = id;
                nodes[n].cost = c;
            }
        }
        if new.distance(goal) <= cfg.goal_tolerance_m
            || grid.segment_safe(new, goal, radius) && new.distance(goal) <= cfg.step_m
        {
            let total = cost + new.distance(goal);
            if best.is_none_or(|(_, b)| total < b) {
                best = Some((id, total));
            }
        }
    }
    let (mut i, _) = best?;
    let mut path = vec![goal];
    loop {
        path.push(nodes[i].p);
        if i == 0 {
            break;
        }
        i = nodes[i].parent;
    }
    path.reverse();
    Some(shortcut(&path, grid, radius))
}

/// Greedy shortcutting: from each waypoint jump to the farthest one reachable in a straight safe line.
pub fn shortcut(path: &[Vec3], grid: &ClearanceGrid, radius: f32) -> Vec<Vec3> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    let mut out = vec![path[0]];
    let mut i = 0;
    while i < path.len() - 1 {
        let mut j = path.len() - 1;
        while j > i + 1 && !grid.segment_safe(path[i], path[j], radius) {
            j -= 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}

/// Length of a polyline, metres.
pub fn path_length(path: &[Vec3]) -> f32 {
    path.windows(2).map(|w| w[0].distance(w[1])).sum()
}
