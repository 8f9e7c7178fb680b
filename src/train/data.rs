//! Training data: complete indoor surfaces cut into localized chunks.
//!
//! A training scene's surface is its observable GT surface (see
//! `sim::ground_truth`), sampled densely and voxel-downsampled at the map's
//! voxel size (the mean sample per voxel), like the map's P̃. A chunk is the
//! `chunk_points` nearest points to a random surface point. **Chunk frame**:
//! origin at the centre of that point's voxel, axes the world's rotated by a
//! multiple of 90° about +Z and optionally mirrored in x (augmentations that
//! keep voxels aligned, so grid cells stay map voxels), metres.
//! The corrupted chunk is the input; the clean chunk is the Chamfer target.

use std::collections::HashMap;
use std::path::Path;

use glam::{IVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::anomaly::corrupt::corrupt;
use crate::anomaly::geometry::to_chunk_frame;
pub use crate::anomaly::recipe::DataConfig;
use crate::error::{Error, Result};
use crate::geom::floor_ivec3;
use crate::scene::Scene;
use crate::scene::procedural::ApartmentSpec;
use crate::scene::suite::TRAINING_SEED_BASE;
use crate::sim::ground_truth::GroundTruth;

/// One mean point per voxel (sorted by voxel), from arbitrary samples.
pub fn voxel_downsample(samples: &[Vec3], voxel_m: f32) -> Vec<Vec3> {
    let mut cells: HashMap<IVec3, (Vec3, u32)> = HashMap::new();
    for p in samples {
        let e = cells
            .entry(floor_ivec3(*p / voxel_m))
            .or_insert((Vec3::ZERO, 0));
        e.0 += *p;
        e.1 += 1;
    }
    let mut v: Vec<(IVec3, Vec3)> = cells
        .into_iter()
        .map(|(k, (s, n))| (k, s / n as f32))
        .collect();
    v.sort_by_key(|(k, _)| (k.z, k.y, k.x));
    v.into_iter().map(|(_, p)| p).collect()
}

/// A training scene's complete surface, voxel-downsampled, with a k-d tree.
pub struct SurfaceCloud {
    pub name: String,
    pub points: Vec<Vec3>,
    tree: ImmutableKdTree<f32, 3>,
}

impl SurfaceCloud {
    pub fn new(name: String, points: Vec<Vec3>) -> Result<Self> {
        if points.len() < 64 {
            return Err(Error::invalid(
                "training scene",
                format!("{name}: only {} surface points", points.len()),
            ));
        }
        let arr: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
        Ok(Self { name, points, tree })
    }

    /// The observable surface of `scene` (all of it when no free space can be
    /// seeded, e.g. a mesh without start poses whose default pose is blocked).
    pub fn from_scene(scene: &Scene, voxel_m: f32, seed: u64) -> Result<Self> {
        let samples = match GroundTruth::build(scene, voxel_m, seed) {
            Ok(gt) if gt.surface_points.len() > 1000 => gt.surface_points,
            _ => scene.mesh.sample_surface(
                (scene.stats.surface_area_m2 as f32
                    * crate::sim::ground_truth::SURFACE_SAMPLES_PER_M2) as usize,
                seed,
            ),
        };
        Self::new(scene.name.clone(), voxel_downsample(&samples, voxel_m))
    }

    /// The points within `radius` of `center` (sorted by distance).
    pub fn within(&self, center: Vec3, radius: f32) -> Vec<Vec3> {
        self.tree
            .query(&center.to_array())
            .within::<SquaredEuclidean<f32>>(radius * radius)
            .execute()
            .into_iter()
            .map(|r| self.points[r.item as usize])
            .collect()
    }

    /// The `n` points nearest to `center` (sorted by distance).
    pub fn nearest(&self, center: Vec3, n: usize) -> Vec<Vec3> {
        let n = std::num::NonZero::new(n.min(self.points.len()).max(1)).expect("n >= 1");
        self.tree
            .query(&center.to_array())
            .nearest_n::<SquaredEuclidean<f32>>(n)
            .execute()
            .into_iter()
            .map(|r| self.points[r.item as usize])
            .collect()
    }
}

/// A training pair in the chunk frame.
pub struct Sample {
    pub input: Vec<Vec3>,
    /// Per input point, the unit direction towards the sensor that saw it
    /// (chunk frame); empty where the source has no sensor (corrupted
    /// complete surface).
    pub view_dirs: Vec<Vec3>,
    /// The Chamfer target (unused when `target_shift` is set).
    pub target: Vec<Vec3>,
    /// A per-point target shift, one per input point (chunk frame, metres):
    /// trained by mean squared error instead of Chamfer
    /// ([`crate::train::observed::ObservedTarget::is_shift`]).
    pub target_shift: Option<Vec<Vec3>>,
    /// Per input point, the weight of its error in a shift target's loss
    /// (empty: all 1).
    pub point_weights: Vec<f32>,
}

/// The training scenes and the deterministic sample stream over them.
pub struct TrainingData {
    pub clouds: Vec<SurfaceCloud>,
    pub config: DataConfig,
}

impl TrainingData {
    /// `n` procedural apartments with seeds from [`TRAINING_SEED_BASE`] (disjoint from proc-10).
    pub fn procedural(n: usize, config: DataConfig) -> Result<Self> {
        let bar = crate::progress::progress(n as u64, "training scenes");
        let clouds = (0..n as u64)
            .map(|i| {
                let seed = TRAINING_SEED_BASE + i;
                let scene = Scene::from_spec(
                    &format!("proc:seed={seed}"),
                    &ApartmentSpec::random(seed),
                    0,
                )?;
                bar.inc(1);
                SurfaceCloud::from_scene(&scene, config.voxel_m, seed)
            })
            .collect::<Result<Vec<_>>>()?;
        bar.finish_and_clear();
        Ok(Self { clouds, config })
    }

    /// Adds every mesh file (.glb/.gltf/.ply/.obj) found in `dir`.
    pub fn add_folder(
        &mut self,
        dir: &Path,
        options: &crate::scene::load::LoadOptions,
    ) -> Result<usize> {
        let files = crate::scene::load::mesh_files(dir)?;
        for (i, f) in files.iter().enumerate() {
            let scene = Scene::from_file(f, options)?;
            self.clouds.push(SurfaceCloud::from_scene(
                &scene,
                self.config.voxel_m,
                i as u64,
            )?);
        }
        Ok(files.len())
    }

    /// Sample `index` of the stream: same index, same sample.
    pub fn sample(&self, seed: u64, index: u64) -> Sample {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let cloud = &self.clouds[rng.random_range(0..self.clouds.len())];
        let center = cloud.points[rng.random_range(0..cloud.points.len())];
        let world = cloud.nearest(center, self.config.chunk_points);
        let target = to_chunk_frame(
            &world,
            center,
            self.config.voxel_m,
            rng.random_range(0..4),
            rng.random_bool(0.5),
        );
        let input = corrupt(&target, &self.config.corruption, &mut rng);
        Sample {
            input,
            view_dirs: Vec::new(),
            target,
            target_shift: None,
            point_weights: Vec::new(),
        }
    }
}
