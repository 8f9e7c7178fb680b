//! map → gain: how much unknown space candidate camera poses would reveal,
//! on the GPU (`shaders/info_gain.wgsl`, all candidates in one dispatch) and
//! its CPU twin [`info_gain_cpu`].
//!
//! Each pose casts a grid of rays (its own pinhole, e.g. 64×64 over the
//! sensor's FOV) to the sensor range, stopping at the first occupied voxel.
//! `unknown_visits` counts (ray, unknown voxel) pairs; `volume_m3` weights
//! each visit by the volume the ray's solid angle sweeps through the voxel
//! (ω·r²·Δs), which estimates the unknown volume in the frustum and removes
//! the double counting of voxels near the camera that many rays cross.

use glam::{Mat4, Vec3};

use super::dda::Dda;
use super::voxel::{FIXED_PER_VOXEL, VoxelState, to_fixed};
use super::voxel_map::GpuVoxelMap;
use super::voxel_map_cpu::CpuVoxelMap;
use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::types::GpuGainParams;
use crate::gpu::{GpuContext, shaders};
use crate::sensor::camera::{Intrinsics, validate_world_from_camera};

/// Information gain of one candidate pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Gain {
    /// (ray, unknown voxel) visits: an exact integer.
    pub unknown_visits: u64,
    /// Estimated unknown volume in the frustum, m³.
    pub volume_m3: f64,
}

fn gain_params(grid: &Intrinsics, pose_count: u32) -> GpuGainParams {
    GpuGainParams {
        fx: grid.fx,
        fy: grid.fy,
        cx: grid.cx,
        cy: grid.cy,
        width: grid.width,
        height: grid.height,
        max_depth_m: grid.max_depth_m,
        pose_count,
        ray_solid_angle: 1.0 / (grid.fx * grid.fy),
        _pad: [0; 3],
    }
}

fn check_inputs(map_config: &super::MapConfig, grid: &Intrinsics, poses: &[Mat4]) -> Result<()> {
    grid.validate()?;
    map_config.check_range(grid.max_depth_m)?;
    for (i, p) in poses.iter().enumerate() {
        validate_world_from_camera(p, &format!("candidate pose {i}"))?;
    }
    Ok(())
}

/// Sums per-ray `[count, weight bits]` into per-pose gains (fixed order).
fn reduce(per_ray: &[[u32; 2]], rays_per_pose: usize, voxel_m: f32) -> Vec<Gain> {
    let v3 = (voxel_m as f64).powi(3);
    per_ray
        .chunks(rays_per_pose.max(1))
        .map(|rays| {
            let mut g = Gain::default();
            let mut w = 0.0f64;
            for r in rays {
                g.unknown_visits += r[0] as u64;
                w += f32::from_bits(r[1]) as f64;
            }
            g.volume_m3 = w * v3;
            g
        })
        .collect()
}

/// CPU twin of `info_gain.wgsl`: the same rays, DDA and weights.
pub fn info_gain_cpu(map: &CpuVoxelMap, poses: &[Mat4], grid: &Intrinsics) -> Result<Vec<Gain>> {
    check_inputs(&map.config, grid, poses)?;
    let per_m = map.config.fixed_per_m();
    let mut per_ray = Vec::with_capacity(poses.len() * grid.pixel_count());
    let solid = 1.0 / (grid.fx * grid.fy);
    for pose in poses {
        let origin = pose.w_axis.truncate();
        for v in 0..grid.height {
            for u in 0..grid.width {
                let dir_cam = grid.ray_dir_camera(u, v);
                let inv_len = 1.0 / dir_cam.length();
                let omega = solid * inv_len * inv_len * inv_len;
                let end = origin + pose.transform_vector3(dir_cam) * grid.max_depth_m;
                per_ray.push(match (to_fixed(origin, per_m), to_fixed(end, per_m)) {
                    (Some(qa), Some(qb)) => ray_gain(map, qa, qb, omega),
                    _ => [0, 0],
                });
            }
        }
    }
    Ok(reduce(&per_ray, grid.pixel_count(), map.voxel_size()))
}

fn ray_gain(map: &CpuVoxelMap, qa: glam::IVec3, qb: glam::IVec3, omega: f32) -> [u32; 2] {
    let mut dda = Dda::new(qa, qb);
    let v0 = dda.v;
    let steps = dda.remaining();
    let dv: Vec3 = (qb - qa).as_vec3() / FIXED_PER_VOXEL as f32;
    let per_visit = dv.length() / steps.max(1) as f32;
    let mut count = 0u32;
    let mut weight = 0.0f32;
    loop {
        match map.state(dda.v) {
            VoxelState::Occupied => break,
            VoxelState::Unknown => {
                let d = dda.v - v0;
                count += 1;
                weight += omega * d.dot(d) as f32 * per_visit;
            }
            VoxelState::Free => {}
        }
        if dda.done() {
            break;
        }
        dda.step();
    }
    [count, weight.to_bits()]
}

/// The information-gain kernel, compiled once.
pub struct InfoGain {
    kernel: Kernel,
}

impl InfoGain {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Self {
            kernel: Kernel::new(ctx, &shaders::INFO_GAIN_RAYS)?,
        })
    }

    /// Gains of all `poses` (world_from_camera) in one dispatch.
    pub fn compute(
        &self,
        ctx: &GpuContext,
        map: &GpuVoxelMap,
        poses: &[Mat4],
        grid: &Intrinsics,
    ) -> Result<Vec<Gain>> {
        check_inputs(&map.config, grid, poses)?;
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        if poses.len() > 65535 {
            return Err(Error::invalid(
                "candidate poses",
                "at most 65535 per dispatch",
            ));
        }
        let (_, keys, voxels) = map.block_buffers();
        let map_params = kernel::uniform_from(ctx, "map params", &map.read_params());
        let params =
            kernel::uniform_from(ctx, "gain params", &gain_params(grid, poses.len() as u32));
        let pose_data: Vec<[f32; 16]> = poses.iter().map(|m| m.to_cols_array()).collect();
        let pose_buf = kernel::storage_from(ctx, "candidate poses", &pose_data)?;
        let n = grid.pixel_count() * poses.len();
        let out = kernel::storage_zeroed(ctx, "gain per ray", n as u64 * 8)?;
        let mut enc = kernel::encoder(ctx, "info_gain");
        self.kernel.record(
            ctx,
            &mut enc,
            &[
                &map_params,
                &params,
                &pose_buf,
                keys,
                &voxels[0],
                &out,
                &voxels[1],
                &voxels[2],
                &voxels[3],
            ],
            [
                kernel::groups(grid.width, 8),
                kernel::groups(grid.height, 8),
                poses.len() as u32,
            ],
        );
        let per_ray: Vec<[u32; 2]> = kernel::submit_and_read(ctx, enc, &out, n)?;
        Ok(reduce(
            &per_ray,
            grid.pixel_count(),
            map.config.voxel_size_m,
        ))
    }
}
