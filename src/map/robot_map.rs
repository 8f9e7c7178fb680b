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

/// Where the robot's map is integrated. On llvmpipe (2 cores) the twin
/// integrates a 480×480 frame of `proc:default` in 60–80 % of the kernels'
/// time (`scage profile map`), and both give the same map there.
pub type MapChoice = crate::gpu::KernelOrTwin;

/// The CPU side of a [`RobotMap`]: the twin and what the GPU map would
/// report beside it.
pub struct CpuRobotMap {
    map: CpuVoxelMap,
    /// Blocks touched by the last frame (each once).
    last_touched: Vec<IVec3>,
    last_unique_ends: u32,
}

/// The GPU side of a [`RobotMap`]: the map and the information-gain
/// kernel over it (compiled only for a map on the GPU).
pub struct GpuRobotMap {
    map: GpuVoxelMap,
    gain: InfoGain,
}

/// The robot's map: the GPU map or its CPU twin ([`MapChoice`]).
pub enum RobotMap {
    Gpu(Box<GpuRobotMap>),
    Cpu(Box<CpuRobotMap>),
}

impl RobotMap {
    pub fn new(ctx: &GpuContext, config: MapConfig, choice: MapChoice) -> Result<Self> {
        Ok(if choice.uses_gpu(ctx) {
            RobotMap::gpu(ctx, GpuVoxelMap::new(ctx, config)?)?
        } else {
            RobotMap::Cpu(Box::new(CpuRobotMap {
                map: CpuVoxelMap::new(config)?,
                last_touched: Vec::new(),
                last_unique_ends: 0,
            }))
        })
    }

    /// A GPU map built elsewhere (`scage map` on a log) as the robot's.
    pub fn gpu(ctx: &GpuContext, map: GpuVoxelMap) -> Result<Self> {
        Ok(RobotMap::Gpu(Box::new(GpuRobotMap {
            map,
            gain: InfoGain::new(ctx)?,
        })))
    }

    /// What planners and metrics read: the GPU map's mirror, or the twin.
    pub fn mirror(&self) -> &CpuVoxelMap {
        match self {
            RobotMap::Gpu(m) => &m.map.mirror,
            RobotMap::Cpu(m) => &m.map,
        }
    }

    /// The map itself, for the end of an episode.
    pub fn into_mirror(self) -> CpuVoxelMap {
        match self {
            RobotMap::Gpu(m) => m.map.mirror,
            RobotMap::Cpu(m) => m.map,
        }
    }

    /// The blocks the last frame touched.
    pub fn last_touched(&self) -> &[IVec3] {
        match self {
            RobotMap::Gpu(m) => &m.map.last_touched,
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
            RobotMap::Gpu(m) => return m.map.integrate_frames(ctx, frames, no_return_is_free),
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
            RobotMap::Gpu(m) => m.map.integrate_ray_ends(ctx, ends, origins),
            RobotMap::Cpu(m) => m.integrate_ends(ends, origins),
        }
    }

    /// Information gain of candidate poses: the GPU kernel over the GPU
    /// map, or its CPU twin over the twin.
    pub fn gains(
        &self,
        ctx: &GpuContext,
        world_from_camera: &[Mat4],
        grid: &Intrinsics,
    ) -> Result<Vec<Gain>> {
        match self {
            RobotMap::Gpu(m) => m.gain.compute(ctx, &m.map, world_from_camera, grid),
            RobotMap::Cpu(m) => info_gain_cpu(&m.map, world_from_camera, grid),
        }
    }

    /// Table sizes and counters; the CPU twin has no slots, growths or GPU bytes.
    pub fn stats(&self) -> MapStats {
        match self {
            RobotMap::Gpu(m) => m.map.stats(),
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
            RobotMap::Gpu(m) => m.map.growth_log(),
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
