//! Δ-Net weight files: Burn's burnpack record (`NAME.bpk`) beside a JSON
//! sidecar (`NAME.json`) holding the model config and how it was trained.
//! The shipped default is embedded in the binary (`default_weights.rs`).

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;

use super::delta_net::{DeltaNet, DeltaNetConfig};
use super::recipe::DataConfig;
use crate::error::{Error, Result};

/// What a weight file's sidecar records.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ModelMeta {
    pub model: DeltaNetConfig,
    pub data: DataConfig,
    /// Training steps taken.
    pub steps: u64,
    /// The command and seed that produced the file.
    pub recipe: String,
    /// Mean Chamfer loss of the last logged steps.
    pub final_loss: f32,
    /// 99th percentile of |Δ| over the points of complete-surface chunks
    /// of training scenes, metres: the scale of
    /// [`super::chunks::Normalisation::Calibrated`] (`None`: not calibrated).
    #[serde(default)]
    pub complete_q99_m: Option<f32>,
    /// The snapshot steps whose parameter-wise mean the weights are
    /// (`scage train --average-snapshots`); empty: the weights of `steps`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub averaged_steps: Vec<u64>,
}

/// The sidecar path of a weight file.
pub fn meta_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Saves `model` and its sidecar atomically.
pub fn save(model: &DeltaNet, meta: &ModelMeta, path: &Path) -> Result<()> {
    let bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| Error::decode(path.display(), "encoding weights", e))?;
    crate::export::write_atomic(path, &bytes)?;
    let json = serde_json::to_vec_pretty(meta).expect("meta serialises");
    crate::export::write_atomic(&meta_path(path), &json)
}

pub(crate) fn parse_meta(text: &str, origin: &str) -> Result<ModelMeta> {
    let mut json: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::decode(origin, "not a Δ-Net sidecar", e))?;
    // Sidecars written before `model.view_dir_input` existed are models of
    // positions only. (Burn's `Config` derive does not default a missing
    // field when reading, so the default is filled in here.)
    if let Some(model) = json.get_mut("model").and_then(|m| m.as_object_mut()) {
        model
            .entry("view_dir_input")
            .or_insert(serde_json::Value::Bool(false));
    }
    let meta: ModelMeta = serde_json::from_value(json)
        .map_err(|e| Error::decode(origin, "not a Δ-Net sidecar", e))?;
    meta.model.validate()?;
    Ok(meta)
}

pub(crate) fn apply(
    meta: ModelMeta,
    bytes: Vec<u8>,
    origin: &str,
    device: &Device,
) -> Result<(DeltaNet, ModelMeta)> {
    let record =
        ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).map_err(|e| {
            Error::decode(
                origin,
                "not a readable burnpack weight file (truncated?)",
                e,
            )
        })?;
    let model = meta
        .model
        .init(device)
        .try_load_record(record)
        .map_err(|e| {
            Error::decode(
                origin,
                "weights do not match the model in the sidecar (wrong file or preset?)",
                e,
            )
        })?;
    Ok((model, meta))
}

/// Copies `model` (built from `cfg`) onto `device`, through Burn's record
/// bytes: the same weights on another backend.
pub fn copy_to_device(model: &DeltaNet, cfg: &DeltaNetConfig, device: &Device) -> Result<DeltaNet> {
    let bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| Error::decode("weights", "encoding weights", e))?;
    let record = ModuleRecord::from_bytes(bytes)
        .map_err(|e| Error::decode("weights", "decoding weights", e))?;
    cfg.init(device)
        .try_load_record(record)
        .map_err(|e| Error::decode("weights", "loading weights", e))
}

/// Loads `path` (and its `.json` sidecar) onto `device`.
pub fn load(path: &Path, device: &Device) -> Result<(DeltaNet, ModelMeta)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mp = meta_path(path);
    let text = std::fs::read_to_string(&mp).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::invalid(
            path.display().to_string(),
            format!(
                "its sidecar {} (the model's config) is missing; a weight file is NAME.bpk \
                 beside NAME.json, as `scage train` writes them",
                mp.display()
            ),
        ),
        _ => Error::io(&mp, e),
    })?;
    let meta = parse_meta(&text, &mp.display().to_string())?;
    apply(meta, bytes, &path.display().to_string(), device)
}
