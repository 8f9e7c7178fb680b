//! # scage — SCene Anomaly Guided Exploration
//!
//! A robot with a depth camera explores an unknown indoor scene by asking
//! which part of its reconstruction contradicts what indoor scenes look like,
//! and going to look at it ("Beyond Frontiers", Kumbar, Raundhal, Krishna).
//!
//! Data flow, one module per stage:
//!
//! ```text
//! scene ──► sensor ──────────► (points) ──► map ──► anomaly ──► plan ──► explore ──► eval
//! mesh,     depth render,        world      occupancy  Δ-Net     clusters, views,   loop    coverage,
//! BVH       back-projection,     frame                 scores    gain, utility,             Chamfer
//!           noise                                                RRT* path
//! ```
//!
//! GPU stages are WGSL kernels under `shaders/` (one file per kernel, shared
//! snippets in `shaders/shared/`), each with a CPU twin used as the test
//! reference. Frames and units: world +Z up, metres; camera x right, y down,
//! z forward; matrices are named `target_from_source` (`world_from_camera`).

pub mod anomaly;
pub mod error;
pub mod eval;
pub mod explore;
pub mod export;
pub mod gpu;
pub mod jobs;
pub mod map;
pub mod plan;
pub mod policy;
pub mod scene;
pub mod sensor;

pub use error::{Error, Result};
