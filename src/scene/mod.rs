//! Scenes: triangle meshes in the world frame (metres, +Z up) from files or
//! the procedural generator, with start poses and a step budget.
//!
//! A scene is named on the command line as
//! - a mesh file: `path/to/scene.glb` (`.gltf`, `.ply`, `.obj`);
//! - `proc:NAME`: a named procedural scene (`default`, `tiny`, or one of the
//!   `proc-10` suite, see `scage scene list`);
//! - `proc:seed=N`: a random apartment drawn from seed `N`.

pub mod bvh;
pub mod furniture;
pub mod load;
pub mod load_gltf;
pub mod load_obj;
pub mod load_ply;
pub mod mesh;
pub mod procedural;
pub mod solid;
pub mod starts;
pub mod suite;
pub mod write_glb;
pub mod write_ply;

use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::sensor::camera::Pose;
use load::LoadOptions;
use mesh::{Aabb, MeshStats, TriangleMesh};
use procedural::ApartmentSpec;

/// Height of generated start poses above the floor, metres.
pub const START_HEIGHT_M: f32 = 1.2;
/// Clearance of generated start poses from any surface, metres.
pub const START_CLEARANCE_M: f32 = 0.6;
/// Start poses sampled for a mesh that lists none ([`Scene::ensure_start_poses`]).
pub const SAMPLED_STARTS: usize = 3;
/// Step budget for scenes that do not declare one.
pub const DEFAULT_STEP_BUDGET: u32 = 300;

/// A scene ready for sensing and exploration.
#[derive(Clone, Debug)]
pub struct Scene {
    /// How it was named (`proc:default`, a file path, ...).
    pub name: String,
    pub mesh: TriangleMesh,
    pub stats: MeshStats,
    /// Space an explorer may visit (and coverage is measured in).
    pub explore_bounds: Aabb,
    /// Start poses in free space (empty for mesh files without a suite entry).
    pub start_poses: Vec<Pose>,
    pub step_budget: u32,
    /// The generator's spec, for procedural scenes.
    pub procedural: Option<procedural::Apartment>,
    /// How the ground truth's free space is found in this mesh
    /// ([`crate::sim::ground_truth`]).
    pub free_space: FreeSpaceRule,
}

/// Which voxels of the explore bounds count as ground-truth free space: the
/// space coverage is measured in.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum FreeSpaceRule {
    /// Every non-surface voxel 6-connected to a start pose. Right for a
    /// closed building: the walls stop the flood.
    #[default]
    Flood,
    /// The same flood, through only the voxels with mesh above them in their
    /// vertical column (inside the explore bounds). For a mesh cut open at a
    /// side, like the Van Gogh room (a room with one wall left out), where the
    /// flood would leave through the opening and count the space behind the
    /// walls and over the ceiling (30 % of that room's flood,
    /// docs/benchmarks.md). Not for a scan without a ceiling. The GT surface
    /// is then what a line of sight from that free space reaches: the outer
    /// faces drop out, the faces seen through an opening stay.
    UnderRoof,
}

impl FreeSpaceRule {
    /// True for the default rule (episodes record the rule only when it is not).
    pub fn is_flood(&self) -> bool {
        *self == FreeSpaceRule::Flood
    }

    /// The rule's name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            FreeSpaceRule::Flood => "flood",
            FreeSpaceRule::UnderRoof => "under-roof",
        }
    }
}

impl Scene {
    /// Loads a scene by its command-line name.
    pub fn load(name: &str, options: &LoadOptions) -> Result<Scene> {
        match name.strip_prefix("proc:") {
            Some(rest) => {
                if let Some(seed) = rest.strip_prefix("seed=") {
                    let seed: u64 = seed.parse().map_err(|_| {
                        Error::invalid(
                            "--scene",
                            format!("{name:?}: seed must be an unsigned integer"),
                        )
                    })?;
                    Scene::from_spec(name, &ApartmentSpec::random(seed), DEFAULT_STEP_BUDGET)
                } else {
                    let named = suite::named_scene(rest).ok_or_else(|| {
                        Error::invalid(
                            "--scene",
                            format!(
                                "unknown procedural scene {rest:?}; known: {} (or proc:seed=N)",
                                suite::all_named()
                                    .iter()
                                    .map(|s| s.name)
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        )
                    })?;
                    Scene::from_spec(name, &named.spec, named.step_budget)
                }
            }
            None => Scene::from_file(Path::new(name), options),
        }
    }

    /// Generates a procedural scene with 3 start poses.
    pub fn from_spec(name: &str, spec: &ApartmentSpec, step_budget: u32) -> Result<Scene> {
        let apartment = procedural::generate(spec)?;
        let (mesh, stats) = apartment.mesh.clone().validated(name)?;
        let start_poses =
            procedural::start_poses(&apartment, 3, START_HEIGHT_M, START_CLEARANCE_M, spec.seed)
                .into_iter()
                .map(|(p, yaw)| Pose::new(p, yaw, 0.0))
                .collect();
        Ok(Scene {
            name: name.to_string(),
            mesh,
            stats,
            explore_bounds: apartment.interior,
            start_poses,
            step_budget,
            procedural: Some(apartment),
            free_space: FreeSpaceRule::Flood,
        })
    }

    /// Loads a mesh file; the explorable bounds are the mesh bounds.
    pub fn from_file(path: &Path, options: &LoadOptions) -> Result<Scene> {
        let (mesh, stats) = load::load_mesh(path, options)?;
        Ok(Scene {
            name: path.display().to_string(),
            explore_bounds: stats.bounds,
            stats,
            mesh,
            start_poses: Vec::new(),
            step_budget: DEFAULT_STEP_BUDGET,
            procedural: None,
            free_space: FreeSpaceRule::Flood,
        })
    }

    /// A pose to look from when none is given: the scene's first start pose,
    /// else the bounds' centre at [`START_HEIGHT_M`] above its floor, looking along +X.
    pub fn default_pose(&self) -> Pose {
        self.start_poses.first().copied().unwrap_or_else(|| {
            let b = self.explore_bounds;
            let c = b.center();
            Pose::new(
                Vec3::new(c.x, c.y, (b.min.z + START_HEIGHT_M).min(b.max.z - 0.1)),
                0.0,
                0.0,
            )
        })
    }

    /// Gives a scene without start poses `n` sampled from its mesh
    /// ([`starts::sample_starts`], seed 0); errors when the mesh has no room for them.
    pub fn ensure_start_poses(&mut self, n: usize) -> Result<()> {
        if self.start_poses.is_empty() {
            let bvh = bvh::FlatBvh::build(&self.mesh)?;
            self.start_poses = starts::sample_starts(self, &bvh, n, 0, &Default::default())?;
        }
        Ok(())
    }

    /// The listed start poses, or [`Scene::default_pose`] when there are none.
    pub fn starts_or_default(&self) -> Vec<Pose> {
        if self.start_poses.is_empty() {
            vec![self.default_pose()]
        } else {
            self.start_poses.clone()
        }
    }
}
