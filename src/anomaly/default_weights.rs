//! The shipped default Δ-Net (`tiny`), embedded in the binary so scage runs
//! with no files beside it. Trained with the recipe recorded in
//! `assets/delta_net_tiny.json` (and in the README).

use burn::prelude::Device;

use super::delta_net::DeltaNet;
use super::weights::{ModelMeta, apply, parse_meta};
use crate::error::Result;

pub const DEFAULT_WEIGHTS: &[u8] = include_bytes!("../../assets/delta_net_tiny.bpk");
pub const DEFAULT_META: &str = include_str!("../../assets/delta_net_tiny.json");

/// Loads the embedded default weights onto `device`.
pub fn load(device: &Device) -> Result<(DeltaNet, ModelMeta)> {
    let meta = parse_meta(DEFAULT_META, "embedded assets/delta_net_tiny.json")?;
    apply(
        meta,
        DEFAULT_WEIGHTS.to_vec(),
        "embedded assets/delta_net_tiny.bpk",
        device,
    )
}
