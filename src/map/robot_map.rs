//! The robot's map as an episode and its planners use it: the GPU map
//! (kernels, its CPU mirror synced after every frame) or the CPU twin
//! itself, which on a CPU rasteriser (llvmpipe) integrates a frame faster
//! than the kernels do there (`scage profile map`; docs/performance.md,
//! eighth look), as the depth renderer and Δ-Net already pick their CPU
//! side on such an adapter.
//!
//! Both give the same map on llvmpipe: there the CPU back-projection is
//! bit-identical to the kernel's (`back_project_cpu`), and on the same ray
//! ends the map twins are exact (`tests/map_gpu_vs_cpu.rs`). On a hardware
//! GPU, whose compiler may round the back-projection differently, `auto`
//! keeps the kernels.

use glam::{IVec3, Mat4, Vec3, Vec4};

use super::info_gain::{Gain, InfoGain, info_gain_cpu};
use super::voxel_map::{MapStats, TableGrowth, rays_per_frame};
use super::{CpuVoxelMap, GpuVoxelMap, MapConfig};
use crate::error::Result;
use crate::gpu::GpuContext;
use crate::sensor::back_project::back_project_cpu;
use crate::sensor::camera::Intrinsics;
use crate::sensor::depth::DepthImage;

/// Where the robot's map is integrated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum MapChoice {
    /// The CPU twin on a CPU rasteriser, the GPU kernels on a hardware GPU.
    /// On llvmpipe (2 cores) the twin integrates a 480×480 frame of
    /// `proc:default` in about 60 % of the kernels' time.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

impl MapChoice {
    /// True when the map on `ctx` is integrated by the GPU kernels.
    pub fn uses_gpu(self, ctx: &GpuContext) -> bool {
        match self {
            MapChoice::Auto => !ctx.is_software(),
            MapChoice::Gpu => true,
            MapChoice::Cpu => false,
        }
    }
}

/// The CPU side of a [`RobotMap`]: the twin and what the GPU map would
/// report beside it.
pub struct CpuRobotMap {
    map: CpuVoxelMap,
    /// Blocks touched by the last frame (each once).
    last_touched: Vec<IVec3>,
    last_unique_ends: u32,
}

/// The robot's map: the GPU map or its CPU twin ([`MapChoice`]).
pub enum RobotMap {
    Gpu(Box<GpuVoxelMap>),
    Cpu(Box<CpuRobotMap>),
}

impl RobotMap {
    pub fn new(ctx: &GpuContext, config: MapConfig, choice: MapChoice) -> Result<Self> {
        Ok(if choice.uses_gpu(ctx) {
            RobotMap::Gpu(Box::new(GpuVoxelMap::new(ctx, config)?))
        } else {
            RobotMap::Cpu(Box::new(CpuRobotMap {
                map: CpuVoxelMap::new(config)?,
                last_touched: Vec::new(),
                last_unique_ends: 0,
            }))
        })
    }

    /// What planners and metrics read: the GPU map's mirror, or the twin.
    pub fn mirror(&self) -> &CpuVoxelMap {
        match self {
            RobotMap::Gpu(m) => &m.mirror,
            RobotMap::Cpu(m) => &m.map,
        }
    }

    /// The map itself, for the end of an episode.
    pub fn into_mirror(self) -> CpuVoxelMap {
        match self {
            RobotMap::Gpu(m) => m.mirror,
            RobotMap::Cpu(m) => m.map,
        }
    }

    /// The blocks the last frame touched.
    pub fn last_touched(&self) -> &[IVec3] {
        match self {
            RobotMap::Gpu(m) => &m.last_touched,
            RobotMap::Cpu(m) => &m.last_touched,
        }
    }

    /// Back-projects `frames` and integrates them, one at a time;
    /// `no_return_is_free` as in [`GpuVoxelMap::integrate_frames`].
    pub fn integrate_frames(
        &mut self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
    ) -> Result<()> {
        let m = match self {
            RobotMap::Gpu(m) => return m.integrate_frames(ctx, frames, no_return_is_free),
            RobotMap::Cpu(m) => m,
        };
        for f in frames {
            m.map.config.check_range(f.intrinsics.max_depth_m)?;
        }
        if frames.is_empty() {
            return Ok(());
        }
        let ends = back_project_cpu(frames, no_return_is_free)?;
        let origins: Vec<Vec3> = frames
            .iter()
            .map(|f| f.world_from_camera.w_axis.truncate())
            .collect();
        m.integrate_ends(&ends, &origins)
    }

    /// Integrates ray ends given on the CPU (`ends.len()` must be a multiple
    /// of `origins.len()`), as [`GpuVoxelMap::integrate_ray_ends`].
    pub fn integrate_ray_ends(
        &mut self,
        ctx: &GpuContext,
        ends: &[Vec4],
        origins: &[Vec3],
    ) -> Result<()> {
        match self {
            RobotMap::Gpu(m) => m.integrate_ray_ends(ctx, ends, origins),
            RobotMap::Cpu(m) => m.integrate_ends(ends, origins),
        }
    }

    /// Information gain of candidate poses: the GPU kernel over the GPU
    /// map, or its CPU twin over the twin.
    pub fn gains(
        &self,
        ctx: &GpuContext,
        kernel: &InfoGain,
        world_from_camera: &[Mat4],
        grid: &Intrinsics,
    ) -> Result<Vec<Gain>> {
        match self {
            RobotMap::Gpu(m) => kernel.compute(ctx, m, world_from_camera, grid),
            RobotMap::Cpu(m) => info_gain_cpu(&m.map, world_from_camera, grid),
        }
    }

    /// Table sizes and counters; the CPU twin has no slots, growths or GPU bytes.
    pub fn stats(&self) -> MapStats {
        match self {
            RobotMap::Gpu(m) => m.stats(),
            RobotMap::Cpu(m) => {
                let (blocks, points) = (m.map.block_count(), m.map.point_count());
                MapStats {
                    frames: m.map.frames,
                    blocks_used: blocks as u32,
                    points_used: points as u32,
                    last_unique_ends: m.last_unique_ends,
                    ..Default::default()
                }
            }
        }
    }

    /// Every GPU table growth (none for the CPU twin, whose tables are Rust hash maps).
    pub fn growth_log(&self) -> &[TableGrowth] {
        match self {
            RobotMap::Gpu(m) => m.growth_log(),
            RobotMap::Cpu(_) => &[],
        }
    }

    /// Which side integrates, in words (for logs and results).
    pub fn kind(&self) -> &'static str {
        match self {
            RobotMap::Gpu(_) => "gpu",
            RobotMap::Cpu(_) => "cpu",
        }
    }
}

impl CpuRobotMap {
    fn integrate_ends(&mut self, ends: &[Vec4], origins: &[Vec3]) -> Result<()> {
        if origins.is_empty() {
            return Ok(());
        }
        let per_frame = rays_per_frame(ends.len(), origins)?;
        self.last_touched.clear();
        for (frame, origin) in ends.chunks_exact(per_frame.max(1)).zip(origins) {
            let (stats, touched) = self.map.integrate_frame_touched(frame, *origin)?;
            self.last_unique_ends = stats.unique_ends as u32;
            self.last_touched.extend(touched);
        }
        self.last_touched.sort_unstable_by_key(|b| (b.z, b.y, b.x));
        self.last_touched.dedup();
        Ok(())
    }
}
