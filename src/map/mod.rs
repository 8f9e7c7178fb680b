//! The robot's memory: a voxel-hashed occupancy map (OctoMap semantics) and
//! the voxel-downsampled point store P̃, on the GPU with an exact CPU twin,
//! plus the queries planners ask of it and the information-gain kernel.

pub mod config;
pub mod cpu_integrate;
pub mod cpu_query;
pub mod dda;
pub mod depth_align;
pub mod export;
mod gpu_integrate;
mod gpu_mirror;
pub mod hash_table;
pub mod info_gain;
pub mod robot_map;
pub mod surface_filter;
pub mod view;
pub mod voxel;
pub mod voxel_map;
pub mod voxel_map_cpu;

pub use config::MapConfig;
pub use cpu_query::MapQuery;
pub use robot_map::{MapChoice, RobotMap};
pub use view::MapView;
pub use voxel::VoxelState;
pub use voxel_map::GpuVoxelMap;
pub use voxel_map_cpu::{CpuVoxelMap, SurfacePoint, view_dir};
