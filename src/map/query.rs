//! Batched map queries on the GPU (`shaders/map_query.wgsl`); the CPU twin
//! is [`CpuVoxelMap::query_raw`], which the planners call on the mirror.

use super::voxel_map::GpuVoxelMap;
use super::voxel_map_cpu::{CpuVoxelMap, MapQuery};
use crate::error::Result;
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::types::GpuMapQuery;
use crate::gpu::{GpuContext, shaders};

/// The query kernel, compiled once.
pub struct MapQueries {
    kernel: Kernel,
}

/// The GPU form of a query (radii converted to fixed units and range-checked).
pub fn to_gpu(map: &CpuVoxelMap, q: &MapQuery) -> Result<GpuMapQuery> {
    let mut g = GpuMapQuery::default();
    match *q {
        MapQuery::State(p) => {
            g.kind = 0;
            g.a = p.extend(0.0).to_array();
        }
        MapQuery::SphereFree { center, radius_m } => {
            g.kind = 1;
            g.a = center.extend(0.0).to_array();
            g.radius_fixed = map.radius_fixed(radius_m)?;
        }
        MapQuery::SegmentFree {
            a,
            b,
            allow_unknown,
        } => {
            g.kind = 2;
            g.a = a.extend(0.0).to_array();
            g.b = b.extend(0.0).to_array();
            g.flags = allow_unknown as u32;
            // Same length check as the CPU twin.
            map.query_raw(q)?;
        }
        MapQuery::NearestOccupied { point, radius_m } => {
            g.kind = 3;
            g.a = point.extend(0.0).to_array();
            g.radius_fixed = map.radius_fixed(radius_m)?;
        }
    }
    Ok(g)
}

impl MapQueries {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Self {
            kernel: Kernel::new(ctx, &shaders::MAP_QUERIES)?,
        })
    }

    /// Raw answers (see map_query.wgsl) for all queries in one dispatch.
    pub fn run(
        &self,
        ctx: &GpuContext,
        map: &GpuVoxelMap,
        queries: &[MapQuery],
    ) -> Result<Vec<u32>> {
        if queries.is_empty() {
            return Ok(Vec::new());
        }
        let gpu: Vec<GpuMapQuery> = queries
            .iter()
            .map(|q| to_gpu(&map.mirror, q))
            .collect::<Result<_>>()?;
        let (_, keys, voxels) = map.block_buffers();
        let params = kernel::uniform_from(ctx, "map params", &map.read_params());
        let qbuf = kernel::storage_from(ctx, "queries", &gpu)?;
        let out = kernel::storage_zeroed(ctx, "answers", queries.len() as u64 * 4)?;
        let mut enc = kernel::encoder(ctx, "map_query");
        self.kernel.record(
            ctx,
            &mut enc,
            &[&params, &qbuf, keys, voxels, &out],
            super::hash_table::grid_2d((queries.len() as u32).div_ceil(64)),
        );
        kernel::submit_and_read(ctx, enc, &out, queries.len())
    }
}
