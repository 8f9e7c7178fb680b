//! The training-data recipe: chunk size, voxel size and corruptions. It is
//! recorded with the weights (`weights::ModelMeta`) so scoring chunks P̃ the
//! way the model was trained; the data stream itself is built by `train::data`.

use super::corrupt::CorruptionConfig;

/// Settings of the training data stream.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DataConfig {
    pub chunk_points: usize,
    pub voxel_m: f32,
    pub corruption: CorruptionConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            chunk_points: 4096,
            voxel_m: 0.05,
            corruption: CorruptionConfig::default(),
        }
    }
}
