//! The simulator: everything an episode knows that the robot does not. The
//! scene mesh, the depth renderer (GPU kernel and CPU twin), the noisy-depth
//! model, and the judge (ground truth, coverage, Chamfer). The episode loop
//! owns it and hands policies only what a robot would have; policies sit
//! before `sim` in the module order and cannot name it.

pub mod ground_truth;
pub mod metrics;
pub mod noise;
pub mod render;
pub mod render_cpu;

use std::sync::Arc;

use glam::{IVec3, Mat4};

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::map::{GpuVoxelMap, MapView};
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::sensor::camera::Intrinsics;
use crate::sensor::depth::DepthImage;
use ground_truth::GroundTruth;
use metrics::{
    CoverageTracker, NearestPoints, SURFACE_MATCH_M, SurfaceMetrics, surface_metrics_against,
};
use noise::{DepthNoise, apply_depth_noise};
use render::DepthRenderer;
use render_cpu::render_depth_cpu;

/// Which implementation renders the simulated depth. Both give the same
/// depth within the twin test's tolerance (2 mm; `tests/depth_gpu_vs_cpu.rs`),
/// not bit for bit, so an episode is reproducible for a given choice and
/// adapter. On llvmpipe the twin rendered the 480×480 frame in 35 ms against
/// the kernel's 42 ms one ray at a time (`scage profile render`, 2 cores);
/// with 2×2 packets its render stage is 2.8× shorter again
/// (docs/performance.md, seventh look).
pub type RendererChoice = crate::gpu::KernelOrTwin;

/// The simulated depth camera: renders a scene and, when set, corrupts each
/// frame with the noise model (seeded by `seed` and the frame's index, so a
/// frame is the same whatever was rendered before it).
pub struct SimCamera {
    pub bvh: FlatBvh,
    /// The GPU kernel; `None`: the CPU twin renders.
    renderer: Option<DepthRenderer>,
    noise: Option<(DepthNoise, u64)>,
}

impl SimCamera {
    /// A camera rendering with the GPU kernel on a hardware GPU and with the
    /// CPU twin on a CPU rasteriser ([`RendererChoice::Auto`]).
    pub fn new(ctx: &GpuContext, scene: &Scene, noise: Option<(DepthNoise, u64)>) -> Result<Self> {
        Self::with_renderer(ctx, scene, noise, RendererChoice::Auto)
    }

    pub fn with_renderer(
        ctx: &GpuContext,
        scene: &Scene,
        noise: Option<(DepthNoise, u64)>,
        choice: RendererChoice,
    ) -> Result<Self> {
        let bvh = FlatBvh::build(&scene.mesh)?;
        let renderer = if choice.uses_gpu(ctx) {
            Some(DepthRenderer::new(ctx, &bvh)?)
        } else {
            None
        };
        Ok(Self {
            bvh,
            renderer,
            noise,
        })
    }

    /// True when the GPU kernel renders (false: the CPU twin).
    pub fn renders_on_gpu(&self) -> bool {
        self.renderer.is_some()
    }

    fn render(
        &self,
        ctx: &GpuContext,
        intrinsics: &Intrinsics,
        world_from_camera: &[Mat4],
    ) -> Result<Vec<DepthImage>> {
        match &self.renderer {
            Some(r) => r.render(ctx, intrinsics, world_from_camera),
            None => render_depth_cpu(&self.bvh, intrinsics, world_from_camera),
        }
    }

    /// Frame number `index` seen from `world_from_camera`.
    pub fn capture(
        &self,
        ctx: &GpuContext,
        intrinsics: &Intrinsics,
        world_from_camera: Mat4,
        index: u64,
    ) -> Result<DepthImage> {
        let mut frames = self.render(ctx, intrinsics, &[world_from_camera])?;
        let frame = frames.pop().expect("one pose, one frame");
        match &self.noise {
            Some((n, seed)) => apply_depth_noise(&frame, n, *seed, index),
            None => Ok(frame),
        }
    }

    /// Frames `0..` of a batch of poses, rendered in as few dispatches as fit.
    pub fn capture_batch(
        &self,
        ctx: &GpuContext,
        intrinsics: &Intrinsics,
        world_from_camera: &[Mat4],
    ) -> Result<Vec<DepthImage>> {
        let frames = self.render(ctx, intrinsics, world_from_camera)?;
        match &self.noise {
            Some((n, seed)) => frames
                .iter()
                .enumerate()
                .map(|(i, f)| apply_depth_noise(f, n, *seed, i as u64))
                .collect(),
            None => Ok(frames),
        }
    }

    /// Captures frame `index` and integrates it into `map` (pixels without a
    /// return carve free space to the range).
    pub fn capture_into(
        &self,
        ctx: &GpuContext,
        map: &mut GpuVoxelMap,
        intrinsics: &Intrinsics,
        world_from_camera: Mat4,
        index: u64,
    ) -> Result<()> {
        let frame = self.capture(ctx, intrinsics, world_from_camera, index)?;
        map.integrate_frames(ctx, std::slice::from_ref(&frame), true)
    }
}

/// The judge of an episode: ground truth of the scene and the coverage so far.
///
/// The surface metrics (Chamfer) are computed off the episode's critical
/// path: the GT samples' index is built on a background thread at
/// construction, and [`Judge::surface_metrics_later`] computes the metrics
/// of a snapshot of P̃ on another one. Both run on a one-thread pool, so
/// they use the core the episode leaves idle (a main-command episode keeps
/// about 1.2 of the 2 cores busy) instead of queueing in front of the
/// renderer's rayon jobs. The values do not depend on where they are
/// computed ([`metrics::surface_metrics_against`] sums in input order).
pub struct Judge {
    /// Shared with the background threads, which read its surface samples.
    pub gt: Arc<GroundTruth>,
    coverage: CoverageTracker,
    /// Nearest-sample index of the GT samples, built once per episode.
    gt_index: Arc<Background<Option<NearestPoints>>>,
}

impl Judge {
    /// Ground truth at the map's voxel size (`seed`: GT surface sampling).
    pub fn new(scene: &Scene, voxel_size_m: f32, seed: u64) -> Result<Self> {
        let gt = Arc::new(GroundTruth::build(scene, voxel_size_m, seed)?);
        let shared = Arc::clone(&gt);
        let gt_index = Arc::new(Background::spawn(move || {
            NearestPoints::new(&shared.surface_points, SURFACE_MATCH_M)
        }));
        Ok(Self {
            coverage: CoverageTracker::new(&gt),
            gt_index,
            gt,
        })
    }

    /// Counts the GT free voxels of `touched_blocks` that `map` has observed.
    pub fn observe(&mut self, map: &dyn MapView, touched_blocks: &[IVec3]) {
        self.coverage.update(&self.gt, map, touched_blocks);
    }

    /// Fraction of GT free space observed so far.
    pub fn coverage(&self) -> f64 {
        self.coverage.coverage(&self.gt)
    }

    /// Fraction of GT free space `map` holds in a state that agrees with
    /// ground truth ([`metrics::correct_coverage`]; a full scan, for the
    /// end of an episode).
    pub fn correct_coverage(&self, map: &dyn MapView) -> f64 {
        metrics::correct_coverage(&self.gt, map)
    }

    /// Chamfer, accuracy and completeness of `map`'s P̃ against the GT surface.
    pub fn surface_metrics(&self, map: &dyn MapView) -> SurfaceMetrics {
        let rec: Vec<glam::Vec3> = map.surface_points().iter().map(|p| p.position).collect();
        surface_metrics_against(&rec, &self.gt.surface_points, self.gt_index.get().as_ref())
    }

    /// [`Judge::surface_metrics`] of `map`'s P̃ as it is now, computed on a
    /// background thread; the map may change meanwhile.
    pub fn surface_metrics_later(&self, map: &dyn MapView) -> Background<SurfaceMetrics> {
        let rec: Vec<glam::Vec3> = map.surface_points().iter().map(|p| p.position).collect();
        let gt = Arc::clone(&self.gt);
        let index = Arc::clone(&self.gt_index);
        Background::spawn(move || {
            surface_metrics_against(&rec, &gt.surface_points, index.get().as_ref())
        })
    }
}

/// A value computed on its own thread (inside a one-thread rayon pool, so
/// its parallel iterators run serially there), joined on first use. A panic
/// in the computation resumes on the thread that asks for the value.
pub struct Background<T> {
    handle: std::sync::Mutex<Option<std::thread::JoinHandle<T>>>,
    value: std::sync::OnceLock<T>,
}

impl<T: Send + 'static> Background<T> {
    /// Runs `f` on a new thread at the lowest CPU priority (nice 19 on
    /// Linux; its pool's worker inherits it): the episode's own stages keep
    /// the cores they ask for, and the background work fills the time they
    /// leave a core idle. Only the timing depends on the priority.
    pub fn spawn(f: impl FnOnce() -> T + Send + 'static) -> Self {
        let handle = std::thread::spawn(move || {
            crate::priority::lower_this_threads_priority();
            match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(pool) => pool.install(f),
                // No pool (threads exhausted): compute on this thread anyway.
                Err(_) => f(),
            }
        });
        Self {
            handle: std::sync::Mutex::new(Some(handle)),
            value: std::sync::OnceLock::new(),
        }
    }

    /// A value already computed.
    pub fn ready(value: T) -> Self {
        Self {
            handle: std::sync::Mutex::new(None),
            value: std::sync::OnceLock::from(value),
        }
    }

    /// The value, waiting for the thread if it has not finished.
    pub fn get(&self) -> &T {
        self.value.get_or_init(|| {
            let handle = self
                .handle
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .take()
                .expect("a background value is joined once");
            handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
    }

    /// The value, by value.
    pub fn wait(self) -> T {
        self.get();
        self.value.into_inner().expect("joined above")
    }
}
