//! Start poses for any mesh (`scage scene starts`, and a `--suite DIR` of
//! meshes without listed starts), chosen the way the procedural suite
//! chooses them but from the mesh alone:
//!
//! 1. **Free at the start height**: [`START_HEIGHT_M`] above the floor of the
//!    explorable bounds, no surface within [`START_CLEARANCE_M`] in any of
//!    128 directions (a Fibonacci sphere of rays).
//! 2. **Inside the building**: every one of 16 horizontal rays and the ray
//!    straight down hit a surface (a point outside the walls, or under an
//!    open sky in a courtyard, sees out in some direction).
//! 3. **In a useful free region**: a flood fill over 10 cm cells at the start
//!    height, through cells where the robot's sphere (0.2 m) fits, reaches at
//!    least `min_free_m2` of floor without touching the bounds' edge (a leak
//!    to the edge means the region is open to the outside).
//!
//! A cut-away or partly scanned mesh (the Van Gogh room of `../shared` lacks
//! one wall; a depth-camera scan ends where the scan ended) has no point that
//! passes 2 and 3: it is open to the outside. With
//! [`StartConfig::bounds_are_walls`] the explorable bounds close it instead,
//! as they confine the robot's planners: a ray that leaves the bounds counts
//! as a hit, and a flood fill that reaches their edge is not a leak.
//!
//! Candidates are drawn uniformly over the bounds from a seeded generator;
//! the starts are picked from the valid ones by farthest-point sampling, so
//! they spread over the building as the procedural ones spread over rooms.
//! Same mesh, same seed: same starts.

use std::collections::{HashSet, VecDeque};

use glam::{IVec2, Vec3, vec3};
use rand::{Rng, SeedableRng};

use super::bvh::FlatBvh;
use super::{START_CLEARANCE_M, START_HEIGHT_M, Scene};
use crate::error::{Error, Result};
use crate::geom::sphere_directions;
use crate::sensor::camera::Pose;

/// Settings of the start sampler.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartConfig {
    /// Height above the bounds' floor, metres.
    pub height_m: f32,
    /// Distance to the nearest surface, metres.
    pub clearance_m: f32,
    /// Radius of the robot the flood fill moves, metres.
    pub robot_radius_m: f32,
    /// Free floor the start's region must reach, m².
    pub min_free_m2: f32,
    /// Random candidates drawn before giving up.
    pub candidates: usize,
    /// Count the explorable bounds as walls (for meshes open to the
    /// outside: cut-aways, partial scans). Off: the mesh must close itself.
    pub bounds_are_walls: bool,
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            height_m: START_HEIGHT_M,
            clearance_m: START_CLEARANCE_M,
            robot_radius_m: 0.2,
            min_free_m2: 4.0,
            candidates: 4000,
            bounds_are_walls: false,
        }
    }
}

/// Flood-fill cell size, metres.
const CELL_M: f32 = 0.1;

/// Why a candidate was rejected (counted for the error message).
#[derive(Default, Debug)]
struct Rejections {
    near_surface: usize,
    outside: usize,
    small_region: usize,
}

struct Sampler<'a> {
    bvh: &'a FlatBvh,
    scene: &'a Scene,
    cfg: StartConfig,
    sphere: Vec<Vec3>,
    robot_dirs: Vec<Vec3>,
    reach: f32,
}

impl Sampler<'_> {
    fn clear(&self, p: Vec3, dirs: &[Vec3], radius: f32) -> bool {
        dirs.iter()
            .all(|d| self.bvh.cast_ray(p, *d, radius).is_none())
    }

    fn enclosed(&self, p: Vec3) -> bool {
        if self.cfg.bounds_are_walls {
            // Every ray ends at a surface or at a face of the bounds.
            return true;
        }
        let horizontal = (0..16).all(|k| {
            let a = std::f32::consts::TAU * k as f32 / 16.0;
            self.bvh
                .cast_ray(p, vec3(a.cos(), a.sin(), 0.0), self.reach)
                .is_some()
        });
        horizontal && self.bvh.cast_ray(p, -Vec3::Z, self.reach).is_some()
    }

    /// Floor area of the free region around `p` (stops once it is large enough);
    /// `None` when the region leaks to the bounds' edge, unless the bounds
    /// are walls.
    fn free_region_m2(&self, p: Vec3) -> Option<f32> {
        let b = self.scene.explore_bounds;
        let lo = IVec2::new(
            (b.min.x / CELL_M).floor() as i32,
            (b.min.y / CELL_M).floor() as i32,
        );
        let hi = IVec2::new(
            (b.max.x / CELL_M).ceil() as i32,
            (b.max.y / CELL_M).ceil() as i32,
        );
        let need = (self.cfg.min_free_m2 / (CELL_M * CELL_M)).ceil() as usize;
        let centre = |c: IVec2| {
            vec3(
                (c.x as f32 + 0.5) * CELL_M,
                (c.y as f32 + 0.5) * CELL_M,
                p.z,
            )
        };
        let start = IVec2::new((p.x / CELL_M).floor() as i32, (p.y / CELL_M).floor() as i32);
        let mut seen = HashSet::from([start]);
        let mut queue = VecDeque::from([start]);
        let mut count = 0usize;
        while let Some(c) = queue.pop_front() {
            count += 1;
            if count >= need {
                return Some(count as f32 * CELL_M * CELL_M);
            }
            for d in [IVec2::X, -IVec2::X, IVec2::Y, -IVec2::Y] {
                let n = c + d;
                if n.x <= lo.x || n.y <= lo.y || n.x >= hi.x - 1 || n.y >= hi.y - 1 {
                    if self.cfg.bounds_are_walls {
                        continue;
                    }
                    return None;
                }
                if seen.insert(n)
                    && self.clear(centre(n), &self.robot_dirs, self.cfg.robot_radius_m)
                {
                    queue.push_back(n);
                }
            }
        }
        Some(count as f32 * CELL_M * CELL_M)
    }

    /// Within the clearance of a side face of the bounds, when they are walls.
    fn near_bounds(&self, p: Vec3) -> bool {
        let b = self.scene.explore_bounds;
        let c = self.cfg.clearance_m;
        self.cfg.bounds_are_walls
            && (p.x - b.min.x < c || b.max.x - p.x < c || p.y - b.min.y < c || b.max.y - p.y < c)
    }

    fn valid(&self, p: Vec3, why: &mut Rejections) -> bool {
        if self.near_bounds(p) || !self.clear(p, &self.sphere, self.cfg.clearance_m) {
            why.near_surface += 1;
            return false;
        }
        if !self.enclosed(p) {
            why.outside += 1;
            return false;
        }
        match self.free_region_m2(p) {
            Some(a) if a >= self.cfg.min_free_m2 => true,
            Some(_) => {
                why.small_region += 1;
                false
            }
            None => {
                why.outside += 1;
                false
            }
        }
    }
}

/// `n` start poses in `scene` (see the module docs), with seeded yaws.
/// Errors naming the scene, what was tried and why candidates failed when
/// fewer than `n` valid poses exist.
pub fn sample_starts(
    scene: &Scene,
    bvh: &FlatBvh,
    n: usize,
    seed: u64,
    cfg: &StartConfig,
) -> Result<Vec<Pose>> {
    if n == 0 {
        return Err(Error::invalid("-n", "expected at least 1 start pose"));
    }
    let b = scene.explore_bounds;
    let z = b.min.z + cfg.height_m;
    if z >= b.max.z - cfg.clearance_m {
        return Err(Error::invalid(
            scene.name.clone(),
            format!(
                "the scene is {:.2} m tall; a start {:.2} m above its floor with {:.2} m clearance does not fit \
                 (is the mesh Z-up? try --up y)",
                b.max.z - b.min.z,
                cfg.height_m,
                cfg.clearance_m
            ),
        ));
    }
    let sampler = Sampler {
        bvh,
        scene,
        cfg: *cfg,
        sphere: sphere_directions(128),
        robot_dirs: sphere_directions(26),
        reach: (b.max - b.min).length() + 1.0,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x57a2_7001);
    let mut valid: Vec<Vec3> = Vec::new();
    let mut why = Rejections::default();
    // Enough valid candidates to spread n starts over the building.
    let wanted = (8 * n).max(16);
    for _ in 0..cfg.candidates {
        if valid.len() >= wanted {
            break;
        }
        let p = vec3(
            rng.random_range(b.min.x..b.max.x),
            rng.random_range(b.min.y..b.max.y),
            z,
        );
        if sampler.valid(p, &mut why) {
            valid.push(p);
        }
    }
    if valid.len() < n {
        // Candidates outside may mean a mesh open to the outside rather
        // than a unit or axis mistake.
        let hint = if why.outside > 0 && !cfg.bounds_are_walls {
            "; is the mesh open (a cut-away, a partial scan)? `scage scene starts --bounds-are-walls` closes it by its bounds"
        } else {
            ""
        };
        return Err(Error::invalid(
            scene.name.clone(),
            format!(
                "found {} valid start pose(s) of {n} in {} candidates at height {z:.2} m \
                 ({} within {:.2} m of a surface, {} outside the building or open to the bounds' edge, \
                 {} in a free region under {:.1} m²); is the mesh Z-up (try --up y) and in metres (--scale)?{hint}",
                valid.len(),
                cfg.candidates,
                why.near_surface,
                cfg.clearance_m,
                why.outside,
                why.small_region,
                cfg.min_free_m2
            ),
        ));
    }
    // Farthest-point sampling from a seeded first pick.
    let mut picked = vec![valid.swap_remove(rng.random_range(0..valid.len()))];
    while picked.len() < n {
        let (i, _) = valid
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let d = picked
                    .iter()
                    .map(|q| q.distance_squared(*p))
                    .fold(f32::INFINITY, f32::min);
                (i, d)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
            .expect("valid has at least n - picked entries");
        picked.push(valid.swap_remove(i));
    }
    Ok(picked
        .into_iter()
        .map(|p| {
            let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            Pose::new(p, yaw, 0.0)
        })
        .collect())
}
