//! # scage — SCene Anomaly Guided Exploration
//!
//! A robot with a depth camera explores an unknown indoor scene by asking
//! which part of its reconstruction contradicts what indoor scenes look like,
//! and going to look at it ("Beyond Frontiers", Kumbar, Raundhal, Krishna).
//!
//! Modules in dependency order: each uses only modules listed before it
//! (checked by `tests/architecture.rs`), so the order is the data flow:
//!
//! ```text
//! error, progress, gpu, geom   leaves: errors, progress bars, the wgpu device, boxes
//! priority  a thread's CPU priority (background work fills idle cores)
//! sensor    the depth camera as the robot knows it: intrinsics, poses, frames, back-projection
//! export    file writers (atomic): PNG, depth PNG, point PLY, splats
//! map       occupancy + P̃ on the GPU with its CPU twin; MapView; information gain
//! anomaly   Δ-Net, the scene prior, and the chunked scorer
//! plan      clusters → views → utility; clearance grid; RRT*
//! policy    SCAGE, frontier, NBVP behind `Policy`, seeing only a PlanContext
//! scene     meshes, loaders, procedural apartments, named suites, BVH
//! logs      real sensor logs (TUM RGB-D, Redwood) read as frames, conventions converted
//! sim       the simulator: renderer (GPU + twin), noise, ground truth, metrics
//! episode   the loop: sim and policy side by side, stage timing
//! train     Δ-Net training data (from scenes) and the training loop
//! bench     suites × policies × starts × runs, resumable, shards, reports
//! jobs      what each command does, as library calls
//! cli       flag parsing and dispatch (`src/main.rs` calls it)
//! ```
//!
//! GPU stages are WGSL kernels under `shaders/` (one file per kernel, shared
//! snippets in `shaders/shared/`), each with a CPU twin used as the test
//! reference. Frames and units: world +Z up, metres; camera x right, y down,
//! z forward; matrices are named `target_from_source` (`world_from_camera`).

// Declared in dependency order (one per group, so rustfmt keeps the order).
pub mod error;

pub mod geom;

pub mod gpu;

pub mod progress;

pub mod priority;

pub mod sensor;

pub mod export;

pub mod map;

pub mod anomaly;

pub mod plan;

pub mod policy;

pub mod scene;

pub mod logs;

pub mod sim;

pub mod episode;

pub mod train;

pub mod bench;

pub mod jobs;

pub mod cli;

pub use error::{Error, Result};
