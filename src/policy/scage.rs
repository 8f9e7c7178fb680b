//! The SCAGE policy: anomaly scores on P̃ → clusters of A = {s > τ} → one
//! view per cluster → merge → validate (free space, line of sight) →
//! information gain of all views in one dispatch → utility → RRT* to the
//! best reachable view. Views already visited, and clusters already looked
//! at, are not chosen again; when no valid view is left at τ, lower
//! thresholds are tried (`relaxed_taus`) before the iteration counts as idle.

use glam::Vec3;

use super::frontier::{FrontierConfig, FrontierPolicy};
use super::{PlanContext, PlanOverlay, Policy, RankedView, Stage, Target};
use crate::anomaly::chunks::{Normalisation, PointScorer, ScoreConfig, normalise};
use crate::error::Result;
use crate::export::depth_png::turbo;
use crate::export::ply::write_points_ply;
use crate::export::write_atomic;
use crate::map::surface_filter::SurfaceFilter;
use crate::plan::blind_cone::{BLIND_CONE_MIN_DZ_M, DrivenPath, in_blind_cones};
use crate::plan::cluster::{Cluster, ClusterConfig, cluster_anomalies};
use crate::plan::rrt_star::{RrtConfig, plan_path};
use crate::plan::utility::{Scored, UtilityKind, rank};
use crate::plan::views::{
    CandidateView, Rejections, ViewConfig, merge_views, validate_views, views_for_clusters,
};
use crate::sensor::camera::Intrinsics;

/// SCAGE settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScageConfig {
    pub cluster: ClusterConfig,
    pub views: ViewConfig,
    pub utility: UtilityKind,
    /// Two-step lookahead discount γ (None: off).
    pub lookahead: Option<f64>,
    pub rrt: RrtConfig,
    /// Rays per side of the information-gain grid.
    pub gain_grid: u32,
    /// Thresholds tried, in order, when no valid unvisited view comes from
    /// τ (`cluster.tau`): once the robot has looked at every strong anomaly
    /// it goes on to the weaker ones instead of stopping.
    pub relaxed_taus: Vec<f32>,
    /// Views within this distance of a visited one are skipped, metres.
    pub visited_radius_m: f32,
    /// Clusters whose anchor lies within this distance of an anchor already
    /// looked at are skipped, metres: an anomaly that is still anomalous
    /// after a close look is intrinsic to the scene, not missing geometry.
    pub inspected_radius_m: f32,
    /// Best-ranked views for which a path is tried per iteration (set by
    /// hand, not tuned).
    pub paths_tried: usize,
    /// Δ-Net scoring: chunking, batching and when a chunk's cached result is
    /// reused (a suite file's `policy_config.scage.score`).
    pub score: ScoreConfig,
    /// Which P̃ points are scored (default: all, the paper's P̃).
    pub surface: SurfaceFilter,
    /// Beyond the paper (None, the default: off): P̃ points in the level
    /// camera's blind cones along the path driven so far, widened by this
    /// margin in metres, get score 0 and the min-max scale is taken over
    /// the rest ([`crate::plan::blind_cone`]). 0.3 m is the shift prior's
    /// target radius; set by that reasoning, not tuned.
    pub blind_cone_margin_m: Option<f32>,
    /// With `blind_cone_margin_m`: the min-max scale stays the one taken
    /// over all of P̃ and the blind points are only set to 0 (label
    /// `+blindmask`; false, the default, is `+blind`'s rescale over the
    /// rest). A diagnostic twin of `+blind`: whether its gain comes from the
    /// zeros or from the rest's scale, which rises when the blind floor held
    /// the largest |Δ|.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub blind_cone_keep_scale: bool,
    /// Beyond the paper (false, the default: off): a valid view whose
    /// information gain is zero (no unknown voxel in its gain grid) is no
    /// target; when none with gain is left at τ, the relaxed thresholds are
    /// tried, as when none is valid. Under the paper's `u = g·s̄/d` such a
    /// view has utility 0, and when every view has 0 the paper's ranking
    /// leaves the choice to the order of the clusters, which on proc-dev
    /// sent the robot metres away to look at seen wall (`plan_NNN.json`,
    /// docs/benchmarks.md, "Views that see nothing unknown").
    pub require_gain: bool,
    /// Beyond the paper (None, the default: off; label `+frontier`): when
    /// the view SCAGE chose would see less unknown volume than this, m³, or
    /// SCAGE finds no target, the iteration takes the frontier policy's
    /// target instead (with the suite's frontier settings). SCAGE's low-gain
    /// view still counts as visited. Why: on noisy proc-dev maps the
    /// filtered variant spent six iterations in a row driving 0.8–9 m to
    /// views of 0–0.5 m³ while the unseen half of `dev-large` lay behind a
    /// door (docs/benchmarks.md, "A frontier fallback"). The label's 1 m³ is
    /// set by that reasoning, between those and the 8–58 m³ of the views
    /// that revealed rooms, not tuned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frontier_fallback_gain_m3: Option<f64>,
}

impl Default for ScageConfig {
    fn default() -> Self {
        Self {
            cluster: ClusterConfig::default(),
            views: ViewConfig::default(),
            utility: UtilityKind::GSOverD,
            lookahead: None,
            rrt: RrtConfig::default(),
            gain_grid: 32,
            relaxed_taus: vec![0.35, 0.2],
            visited_radius_m: 0.5,
            inspected_radius_m: 0.5,
            paths_tried: 8,
            score: ScoreConfig::default(),
            surface: SurfaceFilter::default(),
            blind_cone_margin_m: None,
            blind_cone_keep_scale: false,
            require_gain: false,
            frontier_fallback_gain_m3: None,
        }
    }
}

/// Spacing of the driven-path samples whose blind cones are tested, metres.
const DRIVEN_PATH_SPACING_M: f32 = 0.25;

/// Scores with the `blind` points set to 0. Under min-max the scale is
/// taken over the other points' raw |Δ| (the same [`normalise`] as the
/// scorer's), so the blind floor does not set it, unless `keep_scale`
/// (`+blindmask`): then the scores over all of P̃ are only masked, as a
/// calibrated score, which is absolute, always is.
pub fn without_blind(
    raw: &[f32],
    score: &[f32],
    blind: &[bool],
    normalisation: Normalisation,
    keep_scale: bool,
) -> Result<Vec<f32>> {
    Ok(match normalisation {
        _ if keep_scale => mask(score, blind),
        Normalisation::Calibrated => mask(score, blind),
        Normalisation::MinMax => {
            let kept: Vec<f32> = raw
                .iter()
                .zip(blind)
                .filter(|(_, b)| !**b)
                .map(|(r, _)| *r)
                .collect();
            let mut kept_scores = normalise(&kept, Normalisation::MinMax, None)?.into_iter();
            blind
                .iter()
                .map(|b| match b {
                    true => 0.0,
                    false => kept_scores.next().unwrap_or(0.0),
                })
                .collect()
        }
    })
}

fn mask(score: &[f32], blind: &[bool]) -> Vec<f32> {
    score
        .iter()
        .zip(blind)
        .map(|(s, b)| if *b { 0.0 } else { *s })
        .collect()
}

/// What SCAGE's scoring did over an episode.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ScoringStats {
    /// Scoring calls (one per planning iteration with a non-empty P̃).
    pub calls: usize,
    /// Chunks over all calls, those Δ-Net ran on, and those whose cached result was reused.
    pub chunks: usize,
    pub chunks_run: usize,
    pub chunks_reused: usize,
    /// Chunks that ran because their identity (centre voxel or tile) was
    /// new, not in the last call.
    pub chunks_new_centre: usize,
}

/// How one threshold of one planning iteration went from anomaly clusters
/// to a target: each count is what was left after (or dropped at) that
/// stage, so a stop ("no valid target") can be traced to the stage that
/// emptied the list (`policy_stats.funnel` in `metrics.json`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FunnelRow {
    /// Planning iteration (1-based, as the episode counts them).
    pub iteration: u32,
    pub tau: f32,
    /// Points with s > τ.
    pub anomalous_points: usize,
    pub clusters: usize,
    /// Radius r_k of the widest cluster, metres (0 when there is none).
    /// The paper's clusters are connected components, so a prior that
    /// marks more points joins them into fewer, wider ones, each with one
    /// view aimed at its centroid (docs/benchmarks.md, "The 12000-step
    /// default in exploration").
    pub widest_cluster_m: f32,
    /// Views left after merging.
    pub merged_views: usize,
    /// Views dropped by validation ([`Rejections`]).
    pub rejected: Rejections,
    /// Valid views dropped as near a visited view or an inspected anchor.
    pub visited_or_inspected: usize,
    /// Views dropped for zero information gain ([`ScageConfig::require_gain`]).
    pub no_gain: usize,
    /// Views left for ranking.
    pub candidates: usize,
    /// RRT* attempts, and whether one found a path.
    pub paths_tried: usize,
    pub chosen: bool,
    /// The iteration took the frontier policy's target instead
    /// ([`ScageConfig::frontier_fallback_gain_m3`]).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub frontier_fallback: bool,
}

/// One anomaly cluster as `plan_NNN.json` lists it (`--dump-anomalies`);
/// world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
struct PlanCluster {
    /// Centroid a_k.
    anchor: Vec3,
    /// Largest distance of a member to the anchor, r_k.
    radius_m: f32,
    /// P̃ points in the cluster.
    points: usize,
    /// Mean anomaly score s̄_k, in [0, 1].
    mean_score: f32,
}

/// Writes `plan_NNN.json` beside `anomaly_NNN.ply`: the threshold the
/// iteration ended at, its clusters (largest first) and every valid
/// candidate view, best utility first, with its gain, distance and whether
/// RRT* reached it (`path_found`; the chosen view is the one with `true`).
fn write_plan_dump(
    dir: &std::path::Path,
    iteration: u32,
    tau: f32,
    clusters: &[Cluster],
    ranked: &[RankedView],
) -> Result<()> {
    let clusters: Vec<PlanCluster> = clusters
        .iter()
        .map(|c| PlanCluster {
            anchor: c.anchor,
            radius_m: c.radius_m,
            points: c.members.len(),
            mean_score: c.mean_score,
        })
        .collect();
    let plan = serde_json::json!({
        "iteration": iteration,
        "tau": tau,
        "clusters": clusters,
        "ranked": ranked,
    });
    write_atomic(
        &dir.join(format!("plan_{iteration:03}.json")),
        &serde_json::to_vec_pretty(&plan).expect("plans serialise"),
    )
}

pub struct ScagePolicy {
    pub scorer: Box<dyn PointScorer>,
    pub cfg: ScageConfig,
    pub stats: ScoringStats,
    /// One row per threshold tried per iteration.
    pub funnel: Vec<FunnelRow>,
    name: String,
    visited: Vec<Vec3>,
    /// Anchors of the clusters looked at so far.
    inspected: Vec<Vec3>,
    /// Camera positions the robot drove through, kept only when
    /// `blind_cone_margin_m` is set.
    driven: Option<DrivenPath>,
    /// The frontier policy asked when SCAGE's choice sees too little
    /// (only with `frontier_fallback_gain_m3`).
    fallback: FrontierPolicy,
}

/// The label of the SCAGE variant `cfg` runs (`scage`, `scage[s/d]`,
/// `scage+blend+split`, ...; [`crate::policy::registry::PolicySpec`]'s
/// grammar without `+align` and `*`, which are the episode's, not the
/// policy's): what its settings do, whichever flag or file set them.
pub fn scage_label(cfg: &ScageConfig) -> String {
    let mut name = match cfg.utility {
        UtilityKind::GSOverD => "scage".to_string(),
        u => format!("scage[{}]", u.label()),
    };
    let parts = [
        (cfg.lookahead.is_some(), "+lookahead"),
        (cfg.score.normalisation == Normalisation::Calibrated, "+cal"),
        (
            cfg.score.combine == crate::anomaly::chunks::Combine::Weighted,
            "+blend",
        ),
        (cfg.cluster.max_radius_m.is_some(), "+split"),
        (
            cfg.blind_cone_margin_m.is_some(),
            match cfg.blind_cone_keep_scale {
                true => "+blindmask",
                false => "+blind",
            },
        ),
        (cfg.views.relocate, "+relocate"),
        (cfg.require_gain, "+gain"),
        (cfg.frontier_fallback_gain_m3.is_some(), "+frontier"),
    ];
    for (on, part) in parts {
        if on {
            name.push_str(part);
        }
    }
    name
}

impl ScagePolicy {
    pub fn new(scorer: Box<dyn PointScorer>, cfg: ScageConfig) -> Self {
        let name = scage_label(&cfg);
        let driven = cfg
            .blind_cone_margin_m
            .map(|_| DrivenPath::new(DRIVEN_PATH_SPACING_M));
        Self {
            scorer,
            cfg,
            stats: ScoringStats::default(),
            funnel: Vec::new(),
            name,
            visited: Vec::new(),
            inspected: Vec::new(),
            driven,
            fallback: FrontierPolicy::new(FrontierConfig::default()),
        }
    }

    /// The frontier settings of the fallback (`+frontier`; a suite's
    /// `policy_config.frontier`). Without `frontier_fallback_gain_m3` there
    /// is no fallback and this changes nothing.
    pub fn with_frontier_config(mut self, frontier: FrontierConfig) -> Self {
        self.fallback = FrontierPolicy::new(frontier);
        self
    }

    /// SCAGE's own choice (the paper's loop and the options of `cfg`), with
    /// the information gain of the chosen view, m³.
    fn scage_target(&mut self, ctx: &mut PlanContext) -> Result<Option<(Target, f64)>> {
        ctx.clock.restart();
        let points = self.cfg.surface.apply(ctx.map.surface_points(), ctx.map);
        if points.is_empty() {
            return Ok(None);
        }
        let mut scores = self.scorer.score_points(&points)?;
        let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
        if let (Some(margin), Some(driven)) = (self.cfg.blind_cone_margin_m, &mut self.driven) {
            driven.add_polyline(&[ctx.robot.position]);
            let blind = in_blind_cones(
                &positions,
                driven.positions(),
                ctx.sensor.vfov_rad(),
                margin,
                BLIND_CONE_MIN_DZ_M,
            );
            scores.score = without_blind(
                &scores.raw,
                &scores.score,
                &blind,
                self.cfg.score.normalisation,
                self.cfg.blind_cone_keep_scale,
            )?;
        }
        ctx.clock.lap(Stage::Anomaly);
        self.stats.calls += 1;
        self.stats.chunks += scores.chunks;
        self.stats.chunks_run += scores.chunks_run;
        self.stats.chunks_reused += scores.chunks_reused;
        self.stats.chunks_new_centre += scores.chunks_new_key;
        if let Some(dir) = ctx.dump_dir {
            let colors: Vec<[u8; 3]> = scores.score.iter().map(|s| turbo(*s)).collect();
            write_points_ply(
                &dir.join(format!("anomaly_{:03}.ply", ctx.iteration)),
                &positions,
                Some(&colors),
            )?;
            ctx.clock.restart();
        }

        let floor = ctx.floor_z();
        let k = ctx.sensor;
        let grid_k = Intrinsics::from_fov(
            self.cfg.gain_grid,
            self.cfg.gain_grid,
            k.hfov_rad(),
            k.max_depth_m,
        );
        let mut views = Vec::new();
        let mut gains = Vec::new();
        let mut clusters_used = Vec::new();
        let mut tau_used = self.cfg.cluster.tau;
        // τ first; only when every view of A = {s > τ} is visited, unreachable
        // or invalid (or, with `require_gain`, sees nothing unknown), the
        // relaxed thresholds (lower anomaly, still ranked by s̄).
        for tau in
            std::iter::once(self.cfg.cluster.tau).chain(self.cfg.relaxed_taus.iter().copied())
        {
            let cluster_cfg = ClusterConfig {
                tau,
                ..self.cfg.cluster
            };
            let clusters = cluster_anomalies(&positions, &scores.score, &cluster_cfg);
            let candidates = views_for_clusters(&clusters, &points, &self.cfg.views, floor);
            let candidates = merge_views(candidates, &self.cfg.views);
            let merged_views = candidates.len();
            let rejected;
            (views, rejected) =
                validate_views(candidates, ctx.clearance, ctx.map, &self.cfg.views, floor);
            let valid = views.len();
            views.retain(|v| {
                self.visited
                    .iter()
                    .all(|p| p.distance(v.pose.position) > self.cfg.visited_radius_m)
                    && self
                        .inspected
                        .iter()
                        .all(|a| a.distance(v.anchor) > self.cfg.inspected_radius_m)
            });
            let unvisited = views.len();
            ctx.clock.lap(Stage::Views);
            let poses: Vec<_> = views.iter().map(|v| v.pose.world_from_camera()).collect();
            gains = match poses.is_empty() {
                true => Vec::new(),
                false => ctx
                    .gain
                    .gains(&poses, &grid_k)?
                    .iter()
                    .map(|g| g.volume_m3)
                    .collect(),
            };
            ctx.clock.lap(Stage::Gain);
            if self.cfg.require_gain {
                (views, gains) = views
                    .into_iter()
                    .zip(gains)
                    .filter(|(_, g)| *g > 0.0)
                    .unzip();
            }
            self.funnel.push(FunnelRow {
                iteration: ctx.iteration,
                tau,
                anomalous_points: scores.score.iter().filter(|s| **s > tau).count(),
                clusters: clusters.len(),
                widest_cluster_m: clusters.iter().map(|c| c.radius_m).fold(0.0, f32::max),
                merged_views,
                rejected,
                visited_or_inspected: valid - unvisited,
                no_gain: unvisited - views.len(),
                candidates: views.len(),
                ..FunnelRow::default()
            });
            clusters_used = clusters;
            tau_used = tau;
            if !views.is_empty() {
                break;
            }
        }
        if views.is_empty() {
            if let Some(dir) = ctx.dump_dir {
                write_plan_dump(dir, ctx.iteration, tau_used, &clusters_used, &[])?;
                ctx.clock.restart();
            }
            return Ok(None);
        }

        let scored: Vec<Scored> = views
            .iter()
            .zip(&gains)
            .map(|(v, g)| Scored {
                position: v.pose.position,
                gain_m3: *g,
                mean_score: v.mean_score,
            })
            .collect();
        let order = rank(
            self.cfg.utility,
            &scored,
            ctx.robot.position,
            self.cfg.lookahead,
        );

        let bounds = ctx.sampling_bounds();
        let r = ctx.limits.radius_m;
        let mut ranked: Vec<RankedView> = order
            .iter()
            .map(|&(k, utility)| RankedView {
                pose: views[k].pose,
                anchor: views[k].anchor,
                mean_score: views[k].mean_score,
                cluster_points: views[k].cluster_points,
                gain_m3: scored[k].gain_m3,
                distance_m: ctx.robot.position.distance(views[k].pose.position),
                utility,
                path_found: None,
            })
            .collect();
        let mut chosen: Option<(CandidateView, Vec<Vec3>, f64)> = None;
        let mut paths_tried = 0;
        for (i, (k, _)) in order.iter().enumerate().take(self.cfg.paths_tried) {
            paths_tried += 1;
            let v = views[*k];
            let path = plan_path(
                ctx.robot.position,
                v.pose.position,
                ctx.clearance,
                r,
                &bounds,
                &self.cfg.rrt,
                ctx.seed ^ i as u64,
            );
            ranked[i].path_found = Some(path.is_some());
            if let Some(path) = path {
                chosen = Some((v, path, scored[*k].gain_m3));
                break;
            }
            // Unreachable now: do not try it again.
            self.visited.push(v.pose.position);
        }
        if let Some(row) = self.funnel.last_mut() {
            row.paths_tried = paths_tried;
            row.chosen = chosen.is_some();
        }
        ctx.clock.lap(Stage::Planning);
        if let Some(dir) = ctx.dump_dir {
            write_plan_dump(dir, ctx.iteration, tau_used, &clusters_used, &ranked)?;
            ctx.clock.restart();
        }
        let overlay = PlanOverlay {
            clusters: clusters_used
                .iter()
                .map(|c| (c.anchor, c.radius_m))
                .collect(),
            candidates: views.iter().map(|v| v.pose.position).collect(),
            branch: Vec::new(),
            ranked,
        };
        Ok(chosen.map(|(v, path, gain_m3)| {
            self.visited.push(v.pose.position);
            self.inspected.push(v.anchor);
            let target = Target {
                pose: v.pose,
                path,
                look_around: false,
                overlay,
            };
            (target, gain_m3)
        }))
    }
}

impl Policy for ScagePolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn config_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.cfg).expect("policy configs serialise");
        let weights = self.scorer.describe();
        if !weights.is_null() {
            v["weights"] = weights;
        }
        v
    }

    fn stats_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self.stats).expect("stats serialise");
        v["funnel"] = serde_json::to_value(&self.funnel).expect("funnel rows serialise");
        v
    }

    fn next_target(&mut self, ctx: &mut PlanContext) -> Result<Option<Target>> {
        let (mut target, seen_m3) = match self.scage_target(ctx)? {
            Some((t, gain_m3)) => (Some(t), gain_m3),
            None => (None, 0.0),
        };
        if let Some(min_gain) = self.cfg.frontier_fallback_gain_m3
            && seen_m3 < min_gain
            && let Some(f) = self.fallback.next_target(ctx)?
        {
            if let Some(row) = self.funnel.last_mut() {
                row.frontier_fallback = true;
            }
            target = Some(f);
        }
        if let (Some(t), Some(driven)) = (&target, &mut self.driven) {
            driven.add_polyline(&t.path);
        }
        Ok(target)
    }
}
