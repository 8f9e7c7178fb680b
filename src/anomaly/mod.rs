//! anomalies: Δ-Net, the learned prior of what indoor scenes look like. Given
//! a chunk of the (partial, noisy) reconstruction P̃ it predicts a per-point
//! shift Δ toward the expected complete geometry; |Δ| is the anomaly signal.

pub mod backend;
pub mod chamfer;
pub mod chunks;
pub mod corrupt;
pub mod default_weights;
pub mod delta_net;
pub mod geometry;
pub mod pca;
pub mod recipe;
pub mod serialize;
pub mod weights;
