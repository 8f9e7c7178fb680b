//! The one place that names policies: their kinds, the labels the CLI and
//! the bench use (`scage[s/d]`, `nbvp*`, ...), and how each is built.

use std::path::{Path, PathBuf};

use super::Policy;
use super::frontier::{FrontierConfig, FrontierPolicy};
use super::nbvp::{NbvpConfig, NbvpPolicy};
use super::scage::{ScageConfig, ScagePolicy};
use crate::anomaly::backend::{ModelDevice, NnBackend, choose_device};
use crate::anomaly::chunks::{AnomalyScorer, Combine, Normalisation, ScoreConfig, normalise};
use crate::anomaly::delta_net::DeltaNet;
use crate::anomaly::weights::ModelMeta;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::plan::utility::UtilityKind;

/// Policies by name, for the CLI and the bench.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
pub enum PolicyKind {
    Scage,
    Frontier,
    Nbvp,
}

impl PolicyKind {
    pub fn label(self) -> &'static str {
        match self {
            PolicyKind::Scage => "scage",
            PolicyKind::Frontier => "frontier",
            PolicyKind::Nbvp => "nbvp",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s.trim() {
            "scage" => Some(PolicyKind::Scage),
            "frontier" => Some(PolicyKind::Frontier),
            "nbvp" => Some(PolicyKind::Nbvp),
            _ => None,
        }
    }
}

/// A policy and its options, as the CLI and the bench name them.
#[derive(Clone, Debug)]
pub struct PolicySpec {
    pub kind: PolicyKind,
    pub utility: UtilityKind,
    pub lookahead: Option<f64>,
    /// Noisy depth (the paper's starred rows, e.g. `scage*`).
    pub noisy: bool,
    /// SCAGE with the calibrated score (`scage+cal`, beyond the paper):
    /// |Δ| over the weights' complete-surface scale instead of min-max over
    /// P̃ ([`Normalisation::Calibrated`]).
    pub calibrated: bool,
    /// SCAGE blending a point's |Δ| over its overlapping chunks by depth
    /// (`scage+blend`, beyond the paper; [`Combine::Weighted`]) instead of
    /// taking the largest, which lets chunk-edge values draw seams.
    pub blend_chunks: bool,
    /// SCAGE splitting anomaly clusters wider than
    /// [`DEFAULT_SPLIT_RADIUS_M`] into balls (`scage+split`, beyond the
    /// paper; [`crate::plan::cluster::ClusterConfig::max_radius_m`]).
    pub split_clusters: bool,
    /// SCAGE leaving the sensor's blind cones along the driven path out of
    /// the anomalies (`scage+blind`, beyond the paper;
    /// [`crate::plan::blind_cone`]).
    pub blind_cones: bool,
    /// SCAGE masking the blind cones but keeping the min-max scale over all
    /// of P̃ (`scage+blindmask`, in `+blind`'s place; a diagnostic twin of
    /// it, [`ScageConfig::blind_cone_keep_scale`]). Implies `blind_cones`.
    pub blind_keep_scale: bool,
    /// SCAGE moving a view that fails validation to a fallback position on
    /// the same anchor (`scage+relocate`, beyond the paper, which drops
    /// it; [`crate::plan::views::ViewConfig::relocate`]).
    pub relocate_views: bool,
    /// SCAGE taking no view that sees nothing unknown as a target
    /// (`scage+gain`, after `+relocate`; beyond the paper,
    /// [`ScageConfig::require_gain`]).
    pub require_gain: bool,
    /// SCAGE taking the frontier policy's target when its own view would
    /// see less than [`DEFAULT_FRONTIER_FALLBACK_GAIN_M3`] of unknown volume
    /// (`scage+frontier`, after `+gain`; beyond the paper,
    /// [`ScageConfig::frontier_fallback_gain_m3`]).
    pub frontier_fallback: bool,
    /// Any policy with each frame scaled onto the map before it is
    /// integrated (`+align`, last before `*`; beyond the paper,
    /// [`crate::map::depth_align`]).
    pub align_depth: bool,
    /// Any policy mapping with the carving sensor model (`+carve`, after
    /// `+align`, last before `*`; beyond the paper,
    /// [`crate::map::MapConfig::carving`]): misses outweigh hits, for noisy
    /// depth.
    pub carve: bool,
}

/// Discount of the second target when a bench names `scage+lookahead`.
pub const DEFAULT_LOOKAHEAD_GAMMA: f64 = 0.5;

/// Margin of the blind cones when a label names `+blind` and the suite's
/// `policy_config` sets none, metres: the shift prior's 0.3 m target radius
/// (set by that reasoning, not tuned on any suite).
pub const DEFAULT_BLIND_CONE_MARGIN_M: f32 = 0.3;

/// Largest cluster radius when a label names `+split` and the suite's
/// `policy_config` sets none, metres: a ball of 1 m radius is seen whole
/// from the standoff `r / tan(FOV/2)` = 1.25 m, just above `d_min` (set by
/// that reasoning and not varied; proc-dev, docs/benchmarks.md).
pub const DEFAULT_SPLIT_RADIUS_M: f32 = 1.0;

/// Least unknown volume SCAGE's chosen view must see when a label names
/// `+frontier` and the suite's `policy_config` sets none, m³ (set by
/// reasoning from the plan dumps of one noisy proc-dev episode, between its
/// stalled views' 0–0.5 m³ and the 8–58 m³ of views that revealed rooms;
/// not varied).
pub const DEFAULT_FRONTIER_FALLBACK_GAIN_M3: f64 = 1.0;

impl PolicySpec {
    pub fn new(kind: PolicyKind) -> Self {
        Self {
            kind,
            utility: UtilityKind::GSOverD,
            lookahead: None,
            noisy: false,
            calibrated: false,
            blend_chunks: false,
            split_clusters: false,
            blind_cones: false,
            blind_keep_scale: false,
            relocate_views: false,
            require_gain: false,
            frontier_fallback: false,
            align_depth: false,
            carve: false,
        }
    }

    /// Parses a label: `scage`, `frontier`, `nbvp`, `scage[s]`, `scage[s/d]`,
    /// `scage[g/d]`, `scage+lookahead`, SCAGE's then optionally with `+cal`
    /// (the calibrated score), then `+blend` (chunk values blended by depth),
    /// then `+split` (wide clusters split), then `+blind` (blind cones
    /// left out) or `+blindmask` (masked, the scale kept), then
    /// `+relocate` (invalid views moved), then `+gain`
    /// (views that see nothing unknown are no targets) and then `+frontier`
    /// (the frontier policy's target when SCAGE's sees too little); any policy
    /// then optionally with `+align` (frames scaled onto the map), then
    /// `+carve` (the carving sensor model) and a trailing `*` (noisy depth).
    pub fn parse(label: &str) -> Result<Self> {
        let bad = || {
            Error::invalid(
                "--policies",
                format!(
                    "{label:?}; expected scage, frontier, nbvp, scage[s|s/d|g/d], scage+lookahead, SCAGE's optionally with +cal (calibrated score), then +blend (chunk values blended by depth), then +split (wide clusters split), then +blind (blind cones left out) or +blindmask (masked, the scale kept), then +relocate (invalid views moved), then +gain (views that see nothing unknown are no targets), then +frontier (frontier's target when SCAGE's view sees too little), any policy then with +align (frames scaled onto the map), then +carve (misses outweigh hits in the map) and a trailing * for noisy depth"
                ),
            )
        };
        let mut s = label.trim();
        let noisy = s.ends_with('*');
        s = s.trim_end_matches('*');
        let carve = s.ends_with("+carve");
        s = s.trim_end_matches("+carve");
        let align_depth = s.ends_with("+align");
        s = s.trim_end_matches("+align");
        let frontier_fallback = s.ends_with("+frontier");
        s = s.trim_end_matches("+frontier");
        let require_gain = s.ends_with("+gain");
        s = s.trim_end_matches("+gain");
        let relocate_views = s.ends_with("+relocate");
        s = s.trim_end_matches("+relocate");
        let blind_keep_scale = s.ends_with("+blindmask");
        s = s.trim_end_matches("+blindmask");
        let blind_cones = blind_keep_scale || s.ends_with("+blind");
        if !blind_keep_scale {
            s = s.trim_end_matches("+blind");
        }
        let split_clusters = s.ends_with("+split");
        s = s.trim_end_matches("+split");
        let blend_chunks = s.ends_with("+blend");
        s = s.trim_end_matches("+blend");
        let calibrated = s.ends_with("+cal");
        s = s.trim_end_matches("+cal");
        let lookahead = s.ends_with("+lookahead");
        s = s.trim_end_matches("+lookahead");
        let (base, utility) = match s.split_once('[') {
            Some((b, u)) => {
                let u = u.strip_suffix(']').ok_or_else(bad)?;
                let kind = [
                    UtilityKind::S,
                    UtilityKind::SOverD,
                    UtilityKind::GOverD,
                    UtilityKind::GSOverD,
                ]
                .into_iter()
                .find(|k| k.label() == u)
                .ok_or_else(bad)?;
                (b, kind)
            }
            None => (s, UtilityKind::GSOverD),
        };
        let kind = PolicyKind::parse(base).ok_or_else(bad)?;
        if kind != PolicyKind::Scage
            && (lookahead
                || calibrated
                || blend_chunks
                || split_clusters
                || blind_cones
                || relocate_views
                || require_gain
                || frontier_fallback
                || utility != UtilityKind::GSOverD)
        {
            return Err(bad());
        }
        Ok(Self {
            kind,
            utility,
            lookahead: lookahead.then_some(DEFAULT_LOOKAHEAD_GAMMA),
            noisy,
            calibrated,
            blend_chunks,
            split_clusters,
            blind_cones,
            blind_keep_scale,
            relocate_views,
            require_gain,
            frontier_fallback,
            align_depth,
            carve,
        })
    }

    /// A SCAGE variant of the utility ablation (another utility or the
    /// lookahead), as opposed to the paper's SCAGE and the baselines.
    pub fn is_utility_ablation(&self) -> bool {
        self.kind == PolicyKind::Scage
            && (self.utility != UtilityKind::GSOverD || self.lookahead.is_some())
    }

    /// The label (`scage+blend+split*`, `nbvp+align`, ...): what this spec
    /// runs with the default settings ([`effective_label`] writes both).
    pub fn label(&self) -> String {
        effective_label(self, &PolicyConfigs::default())
    }
}

/// The Δ-Net a SCAGE policy scores with.
pub struct LoadedModel {
    pub model: DeltaNet,
    pub meta: ModelMeta,
    pub device: ModelDevice,
    /// Further networks of `meta`'s architecture whose |Δ| is averaged with
    /// `model`'s (beyond the paper; empty: the paper's single network).
    pub ensemble: Vec<DeltaNet>,
}

impl LoadedModel {
    /// Loads `weights` (a `.bpk` with its `.json` sidecar), or the embedded
    /// shipped weights when `None`, onto the Burn device `backend` picks.
    pub fn load(
        weights: Option<&Path>,
        backend: NnBackend,
        ctx: Option<&GpuContext>,
    ) -> Result<Self> {
        let device = choose_device(ctx, backend)?;
        let (model, meta) = match weights {
            Some(p) => crate::anomaly::weights::load(p, &device.device)?,
            None => crate::anomaly::default_weights::load(&device.device)?,
        };
        Ok(Self {
            model,
            meta,
            device,
            ensemble: Vec::new(),
        })
    }

    /// Adds the weight files `paths` as ensemble members. Each must have the
    /// architecture and chunk/voxel settings of the first network (they
    /// score the same chunk inputs). An ensemble has no calibration
    /// (`complete_q99_m` is per network), so `--normalisation calibrated`
    /// is refused with it.
    pub fn with_ensemble_files(mut self, paths: &[PathBuf]) -> Result<Self> {
        for p in paths {
            let (net, meta) = crate::anomaly::weights::load(p, &self.device.device)?;
            let same_input = meta.data.voxel_m == self.meta.data.voxel_m
                && meta.data.chunk_points == self.meta.data.chunk_points;
            if meta.model != self.meta.model || !same_input {
                return Err(Error::invalid(
                    "--ensemble-weights",
                    format!(
                        "{}: expected the architecture, voxel and chunk size of the first \
                         weights (the same preset and data recipe)",
                        p.display()
                    ),
                ));
            }
            self.ensemble.push(net);
        }
        if !paths.is_empty() {
            self.meta.complete_q99_m = None;
        }
        Ok(self)
    }

    /// Networks whose |Δ| is averaged: 1 + the ensemble's (as the
    /// scorer's [`AnomalyScorer::networks`]).
    pub fn networks(&self) -> usize {
        1 + self.ensemble.len()
    }

    /// What an episode scored with this model records
    /// ([`crate::anomaly::chunks::describe_weights`]).
    pub fn describe(&self) -> serde_json::Value {
        crate::anomaly::chunks::describe_weights(&self.meta, self.networks())
    }

    /// An anomaly scorer of these networks with `score`.
    pub fn scorer(&self, score: ScoreConfig) -> AnomalyScorer {
        AnomalyScorer::new(
            self.model.clone(),
            self.meta.clone(),
            self.device.clone(),
            score,
        )
        .with_ensemble(self.ensemble.clone())
    }
}

/// The settings of every policy, as a suite file's `policy_config` (any
/// subset; unnamed fields keep their defaults) or the defaults.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfigs {
    pub scage: ScageConfig,
    pub frontier: FrontierConfig,
    pub nbvp: NbvpConfig,
}

/// The SCAGE settings `spec` runs with under `configs`: the file's or
/// suite's settings with the label's options on top. A label's `+blend`
/// sets the chunk combination, its `+split` and `+blind` the defaults of
/// radius and margin where the settings name none, and its utility and
/// lookahead override the settings'. A setting that keeps the blind-cone
/// scale switches the cones on, as `+blindmask` does.
pub fn scage_config(spec: &PolicySpec, configs: &PolicyConfigs) -> ScageConfig {
    let mut score = configs.scage.score;
    if spec.calibrated {
        score.normalisation = Normalisation::Calibrated;
    }
    if spec.blend_chunks {
        score.combine = Combine::Weighted;
    }
    let blind_cone_keep_scale = configs.scage.blind_cone_keep_scale || spec.blind_keep_scale;
    let blind_cone_margin_m = configs
        .scage
        .blind_cone_margin_m
        .or((spec.blind_cones || blind_cone_keep_scale).then_some(DEFAULT_BLIND_CONE_MARGIN_M));
    let mut cluster = configs.scage.cluster;
    cluster.max_radius_m = cluster
        .max_radius_m
        .or(spec.split_clusters.then_some(DEFAULT_SPLIT_RADIUS_M));
    let mut views = configs.scage.views;
    views.relocate |= spec.relocate_views;
    ScageConfig {
        blind_cone_keep_scale,
        require_gain: configs.scage.require_gain || spec.require_gain,
        frontier_fallback_gain_m3: configs.scage.frontier_fallback_gain_m3.or(spec
            .frontier_fallback
            .then_some(DEFAULT_FRONTIER_FALLBACK_GAIN_M3)),
        cluster,
        views,
        utility: spec.utility,
        lookahead: spec.lookahead,
        score,
        blind_cone_margin_m,
        ..configs.scage.clone()
    }
}

/// The settings an episode of `spec` under `configs` records as its
/// `policy_config` ([`Policy::config_json`]), without SCAGE's `weights`
/// (the bench checks those on their own).
pub fn settings_json(spec: &PolicySpec, configs: &PolicyConfigs) -> serde_json::Value {
    let v = match spec.kind {
        PolicyKind::Scage => serde_json::to_value(scage_config(spec, configs)),
        PolicyKind::Frontier => serde_json::to_value(configs.frontier),
        PolicyKind::Nbvp => serde_json::to_value(configs.nbvp),
    };
    v.expect("policy configs serialise")
}

/// The label of what `spec` runs under `configs`. It differs from
/// `spec.label()` where the settings switch on an option the label does
/// not name: `scage` with `"combine": "weighted"` runs `scage+blend`.
pub fn effective_label(spec: &PolicySpec, configs: &PolicyConfigs) -> String {
    let mut label = match spec.kind {
        PolicyKind::Scage => crate::policy::scage::scage_label(&scage_config(spec, configs)),
        k => k.label().to_string(),
    };
    if spec.align_depth {
        label.push_str("+align");
    }
    if spec.carve {
        label.push_str("+carve");
    }
    if spec.noisy {
        label.push('*');
    }
    label
}

/// Builds the policy `spec` names with `configs` (SCAGE needs the model; a
/// spec's utility and lookahead override the SCAGE config's).
pub fn make_policy(
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    configs: &PolicyConfigs,
) -> Result<Box<dyn Policy>> {
    Ok(match spec.kind {
        PolicyKind::Scage => {
            let m = model.ok_or_else(|| Error::invalid("--policy scage", "needs Δ-Net weights"))?;
            let cfg = scage_config(spec, configs);
            // Refuse weights without a calibration now, not at the first
            // scoring call some steps into the episode.
            normalise(&[], cfg.score.normalisation, m.meta.complete_q99_m)?;
            let scorer = m.scorer(cfg.score);
            Box::new(ScagePolicy::new(Box::new(scorer), cfg).with_frontier_config(configs.frontier))
        }
        PolicyKind::Frontier => Box::new(FrontierPolicy::new(configs.frontier)),
        PolicyKind::Nbvp => Box::new(NbvpPolicy::new(configs.nbvp)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_suite_can_set_scoring_and_unknown_fields_are_refused() {
        let c: PolicyConfigs =
            serde_json::from_str(r#"{"scage": {"score": {"reuse_tolerance_m": null}}}"#).unwrap();
        let default = crate::anomaly::chunks::ScoreConfig::default();
        assert!(default.reuse_tolerance_m.is_some());
        assert_eq!(c.scage.score.reuse_tolerance_m, None);
        assert_eq!(c.scage.score.chunk_points, default.chunk_points);
        assert!(
            serde_json::from_str::<PolicyConfigs>(r#"{"scage": {"score": {"reuse": 1}}}"#).is_err()
        );
    }

    #[test]
    fn settings_json_is_what_the_policy_records() {
        let model = LoadedModel::load(None, NnBackend::Flex, None).unwrap();
        let configs: PolicyConfigs = serde_json::from_str(
            r#"{"scage": {"score": {"smooth_radius_m": 0.1}, "surface": {"occupied_only": true}},
                "nbvp": {"nodes": 60}}"#,
        )
        .unwrap();
        for label in [
            "scage",
            "scage+split+blind*",
            "scage+blend",
            "scage+gain",
            "scage+split+blind+frontier",
            "frontier",
            "nbvp",
        ] {
            let spec = PolicySpec::parse(label).unwrap();
            for c in [&PolicyConfigs::default(), &configs] {
                let mut recorded = make_policy(&spec, Some(&model), c).unwrap().config_json();
                if let Some(o) = recorded.as_object_mut() {
                    o.remove("weights");
                }
                assert_eq!(recorded, settings_json(&spec, c), "{label}");
            }
        }
    }

    #[test]
    fn an_effective_label_names_what_the_settings_switch_on() {
        let defaults = PolicyConfigs::default();
        for l in [
            "scage",
            "scage*",
            "scage[s/d]+lookahead",
            "scage+cal+blend+split+blind+relocate+align*",
            "scage+cal+blend+split+blind+relocate+align+carve*",
            "scage+split+blind+relocate+gain+align+carve*",
            "scage+split+blindmask*",
            "scage+gain",
            "scage+split+blind+gain+frontier*",
            "scage+frontier",
            "nbvp+align*",
            "nbvp+carve*",
            "frontier",
        ] {
            let spec = PolicySpec::parse(l).unwrap();
            assert_eq!(effective_label(&spec, &defaults), l);
        }
        let mut c = PolicyConfigs::default();
        c.scage.score.combine = Combine::Weighted;
        c.scage.cluster.max_radius_m = Some(0.7);
        let scage = PolicySpec::parse("scage*").unwrap();
        assert_eq!(effective_label(&scage, &c), "scage+blend+split*");
        let named = PolicySpec::parse("scage+blend+split*").unwrap();
        assert_eq!(effective_label(&named, &c), named.label());
        // The settings' radius wins over the label's default.
        assert_eq!(scage_config(&named, &c).cluster.max_radius_m, Some(0.7));
        let nbvp = PolicySpec::parse("nbvp").unwrap();
        assert_eq!(effective_label(&nbvp, &c), "nbvp");
        // Keeping the scale means masking the blind cones, at the label's margin.
        let mut keep = PolicyConfigs::default();
        keep.scage.blind_cone_keep_scale = true;
        let paper = PolicySpec::parse("scage").unwrap();
        assert_eq!(effective_label(&paper, &keep), "scage+blindmask");
        assert_eq!(
            scage_config(&paper, &keep).blind_cone_margin_m,
            Some(DEFAULT_BLIND_CONE_MARGIN_M)
        );
        // A fallback threshold in the settings runs, and is named, +frontier;
        // the settings' threshold wins over the label's default.
        let mut fallback = PolicyConfigs::default();
        fallback.scage.frontier_fallback_gain_m3 = Some(2.5);
        assert_eq!(effective_label(&paper, &fallback), "scage+frontier");
        let named = PolicySpec::parse("scage+frontier").unwrap();
        assert_eq!(
            scage_config(&named, &fallback).frontier_fallback_gain_m3,
            Some(2.5)
        );
    }

    #[test]
    // Label parsing and round trips are tested in tests/explore.rs.
    fn ablations_are_recognised_from_labels() {
        let ablation = |l: &str| PolicySpec::parse(l).unwrap().is_utility_ablation();
        assert!(ablation("scage[s]") && ablation("scage[g/d]") && ablation("scage+lookahead*"));
        assert!(!ablation("scage") && !ablation("scage*") && !ablation("nbvp"));
        assert!(PolicySpec::parse("nbvp[s]").is_err());
        assert!(PolicySpec::parse("frontier+lookahead").is_err());
        assert!(PolicySpec::parse("nbvp+cal").is_err());
        let cal = PolicySpec::parse("scage[g/d]+lookahead+cal*").unwrap();
        assert!(cal.calibrated && cal.noisy && cal.lookahead.is_some());
        assert_eq!(cal.label(), "scage[g/d]+lookahead+cal*");
        assert!(!ablation("scage+cal") && !ablation("scage+cal+blind*"));
        assert!(PolicySpec::parse("nbvp+blind").is_err());
        let blend = PolicySpec::parse("scage+cal+blend+blind*").unwrap();
        assert!(blend.blend_chunks && blend.calibrated && blend.blind_cones && blend.noisy);
        assert_eq!(blend.label(), "scage+cal+blend+blind*");
        assert!(!ablation("scage+blend") && PolicySpec::parse("frontier+blend").is_err());
        assert!(PolicySpec::parse("scage+blind+blend").is_err());
        let mask = PolicySpec::parse("scage+split+blindmask").unwrap();
        assert!(mask.blind_keep_scale && mask.blind_cones && mask.split_clusters);
        assert!(!PolicySpec::parse("scage+blind").unwrap().blind_keep_scale);
        let cfg = scage_config(&mask, &PolicyConfigs::default());
        assert!(cfg.blind_cone_keep_scale && cfg.blind_cone_margin_m.is_some());
        assert!(PolicySpec::parse("scage+blind+blindmask").is_err());
        assert!(PolicySpec::parse("nbvp+blindmask").is_err());
        let split = PolicySpec::parse("scage+blend+split+blind*").unwrap();
        assert!(split.split_clusters && split.blend_chunks && split.blind_cones);
        assert_eq!(split.label(), "scage+blend+split+blind*");
        assert!(!ablation("scage+split") && PolicySpec::parse("nbvp+split").is_err());
        assert!(PolicySpec::parse("scage+split+blend").is_err());
        let relocate = PolicySpec::parse("scage+split+blind+relocate*").unwrap();
        assert!(relocate.relocate_views && relocate.split_clusters && relocate.blind_cones);
        assert!(
            relocate.noisy
                && !PolicySpec::parse("scage+split+blind*")
                    .unwrap()
                    .relocate_views
        );
        assert!(PolicySpec::parse("scage+relocate+blind").is_err());
        assert!(PolicySpec::parse("frontier+relocate").is_err());
        let gain = PolicySpec::parse("scage+split+relocate+gain*").unwrap();
        assert!(gain.require_gain && gain.relocate_views && gain.split_clusters && gain.noisy);
        assert!(!PolicySpec::parse("scage+relocate").unwrap().require_gain);
        assert!(PolicySpec::parse("scage+gain+relocate").is_err());
        assert!(PolicySpec::parse("nbvp+gain").is_err());
        let fallback = PolicySpec::parse("scage+split+blind+frontier*").unwrap();
        assert!(fallback.frontier_fallback && fallback.blind_cones && !fallback.require_gain);
        assert_eq!(
            scage_config(&fallback, &PolicyConfigs::default()).frontier_fallback_gain_m3,
            Some(DEFAULT_FRONTIER_FALLBACK_GAIN_M3)
        );
        assert!(PolicySpec::parse("scage+frontier+gain").is_err());
        assert!(PolicySpec::parse("nbvp+frontier").is_err());
        assert!(PolicySpec::parse("frontier+frontier").is_err());
        // +align is a mapping option: every policy takes it, last before *.
        for label in [
            "scage+split+blind+align*",
            "nbvp+align*",
            "frontier+align",
            "scage+align",
        ] {
            let spec = PolicySpec::parse(label).unwrap();
            assert!(spec.align_depth, "{label}");
            assert_eq!(spec.noisy, label.ends_with('*'), "{label}");
            assert_eq!(spec.label(), label);
        }
        assert!(!PolicySpec::parse("nbvp*").unwrap().align_depth);
        assert!(PolicySpec::parse("scage+align+blind").is_err());
        assert!(PolicySpec::parse("nbvp*+align").is_err());
        // +carve too, after +align.
        for label in [
            "scage+split+blind+align+carve*",
            "nbvp+carve*",
            "frontier+carve",
            "scage+carve",
        ] {
            let spec = PolicySpec::parse(label).unwrap();
            assert!(spec.carve, "{label}");
            assert_eq!(spec.align_depth, label.contains("+align"), "{label}");
            assert_eq!(spec.noisy, label.ends_with('*'), "{label}");
            assert_eq!(spec.label(), label);
        }
        assert!(!PolicySpec::parse("nbvp+align*").unwrap().carve);
        assert!(PolicySpec::parse("nbvp+carve+align").is_err());
        assert!(PolicySpec::parse("scage+carve+blind").is_err());
    }
}
