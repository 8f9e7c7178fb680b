//! Evaluation: ground truth from the scene mesh, coverage and Chamfer metrics.

pub mod bench;
pub mod ground_truth;
pub mod metrics;
