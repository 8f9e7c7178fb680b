//! The shipped default Δ-Net, embedded in the binary so scage runs with no
//! files beside it: the `fast` preset trained on partial maps to point at
//! unseen surface (`--data observed --target shift`), recipe and
//! calibration in `assets/delta_net_fast_shift.json` (and in the README).
//!
//! Why this model and not the paper's reconstruction prior
//! (`assets/delta_net_tiny.bpk`, still shipped as a file for `--weights`):
//! on held-out maps it finds unseen surface better than both non-learned
//! scores, where the `tiny` model is below local sparsity; with noisy depth
//! SCAGE keeps exploring with it, where with `tiny` it stops early on most
//! scenes; and it runs about twice as fast. With the paper's rule on clean
//! depth it explores the proc-dev tuning suite worse than `tiny` (measured,
//! docs/benchmarks.md, "Choosing the default prior"). Its 12000 training
//! steps were chosen on the validation apartments (docs/benchmarks.md,
//! "How many steps" and "12000 steps"; 4000 until 2026-12-24, then 8000).

use burn::prelude::Device;

use super::delta_net::DeltaNet;
use super::weights::{ModelMeta, apply, parse_meta};
use crate::error::Result;

pub const DEFAULT_WEIGHTS: &[u8] = include_bytes!("../../assets/delta_net_fast_shift.bpk");
pub const DEFAULT_META: &str = include_str!("../../assets/delta_net_fast_shift.json");

/// Loads the embedded default weights onto `device`.
pub fn load(device: &Device) -> Result<(DeltaNet, ModelMeta)> {
    let meta = parse_meta(DEFAULT_META, "embedded assets/delta_net_fast_shift.json")?;
    apply(
        meta,
        DEFAULT_WEIGHTS.to_vec(),
        "embedded assets/delta_net_fast_shift.bpk",
        device,
    )
}
