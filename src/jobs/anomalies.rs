//! `scage anomalies`: build a partial map of a scene from a few views, score
//! P̃ with Δ-Net, and write the anomaly maps; optionally evaluate how well the
//! scores find unobserved surface (AUROC) next to non-learned baselines.

use std::path::PathBuf;

use glam::{IVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::Serialize;

use crate::anomaly::chunks::{AnomalyScorer, ScoreConfig, smooth_over_neighbours};
use crate::anomaly::pca::{check_level, encoder_features, pca_rgb};
use crate::error::Result;
use crate::export::depth_png::turbo;
use crate::export::ply::write_points_ply;
use crate::export::splat::write_splat_png;
use crate::gpu::GpuContext;
use crate::map::{CpuVoxelMap, GpuVoxelMap, MapConfig, SurfacePoint, VoxelState};
use crate::scene::{FreeSpaceRule, Scene};
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sim::SimCamera;
use crate::sim::ground_truth::GroundTruth;

/// Options of `scage anomalies`.
#[derive(Clone, Debug)]
pub struct AnomalyJob {
    /// Views that build the partial map; empty: `spin` views at the first start pose.
    pub poses: Vec<Pose>,
    pub spin: usize,
    pub intrinsics: Intrinsics,
    pub map: MapConfig,
    pub score: ScoreConfig,
    /// Which P̃ points are scored and evaluated (default: all).
    pub surface: crate::map::surface_filter::SurfaceFilter,
    pub out_dir: PathBuf,
    /// Compute AUROC against the scene's unobserved GT surface.
    pub evaluate: bool,
    /// Encoder level for the PCA feature dump (`None`: skip it).
    pub pca_level: Option<usize>,
    /// Depth noise model and its seed (`None`: clean depth).
    pub noise: Option<(crate::sim::noise::DepthNoise, u64)>,
    pub seed: u64,
}

/// AUROC of each detector at finding P̃ points near unobserved GT surface.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct AurocReport {
    /// P̃ points within 0.15 m of GT surface the map has not observed.
    pub positives: usize,
    pub negatives: usize,
    /// The ground truth's free-space rule the labels come from (recorded
    /// when it is not `flood`: it decides which surface is observable).
    #[serde(skip_serializing_if = "FreeSpaceRule::is_flood")]
    pub free_space: FreeSpaceRule,
    pub delta_net: f64,
    /// Baseline: fraction of unknown voxels within ±2 voxels.
    pub unknown_neighbourhood: f64,
    /// Baseline: sparsity, 1 / (P̃ points within 0.15 m).
    pub sparsity: f64,
    /// Mean distance from a P̃ point to the nearest GT surface sample,
    /// metres: how far depth noise moved the map off the surface.
    pub map_to_surface_mean_m: f64,
    /// Positives only through unseen surface behind them ([`behind_surface`]:
    /// the far face of a thin wall or panel), a diagnostic of the label.
    #[serde(default)]
    pub positives_behind_surface: usize,
    /// AUROC of the three scores with those positives left out (a
    /// diagnostic of what a shape prior could find; issue 13's bar is on
    /// the full labels).
    #[serde(default)]
    pub without_behind: DetectorValues,
    /// Average precision of the same three scores (the positives' share
    /// of points is the value a random score gets).
    #[serde(default)]
    pub average_precision: DetectorValues,
    /// With `--smooth-radius-m R`: AUROC of the two non-learned scores
    /// after the same smoothing as |Δ| (so a smoothed prior is also set
    /// beside smoothed baselines); `delta_net` repeats the prior's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothed: Option<DetectorValues>,
}

/// One value per detector.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DetectorValues {
    pub delta_net: f64,
    pub unknown_neighbourhood: f64,
    pub sparsity: f64,
}

#[derive(Debug, Serialize)]
pub struct AnomalySummary {
    pub scene: String,
    pub frames: usize,
    /// The partial map was built from noisy depth.
    pub noisy_depth: bool,
    pub points: usize,
    pub chunks: usize,
    pub raw_delta_max_m: f32,
    pub raw_delta_mean_m: f32,
    pub anomalous_fraction: f32,
    pub auroc: Option<AurocReport>,
    pub model: String,
    /// Networks whose |Δ| was averaged (1: the paper's single Δ-Net; more
    /// with `--ensemble-weights`, `model` is the first one's recipe).
    pub networks: usize,
}

/// Views for a partial map: `spin` yaw steps covering half a turn at the first start pose.
pub fn partial_views(scene: &Scene, spin: usize) -> Vec<Pose> {
    let n = spin.max(1);
    let start = scene.default_pose();
    (0..n)
        .map(|i| start.yaw_step(i, n, std::f32::consts::PI, -0.15))
        .collect()
}

/// Area under the ROC curve of `scores` for boolean `labels` (ties count half).
pub fn auroc(scores: &[f32], labels: &[bool]) -> f64 {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| {
        scores[a]
            .partial_cmp(&scores[b])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // Average ranks over ties.
    let mut ranks = vec![0.0f64; scores.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && scores[idx[j + 1]] == scores[idx[i]] {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            ranks[idx[k]] = r;
        }
        i = j + 1;
    }
    let pos = labels.iter().filter(|l| **l).count() as f64;
    let neg = labels.len() as f64 - pos;
    if pos == 0.0 || neg == 0.0 {
        return f64::NAN;
    }
    let rank_sum: f64 = ranks
        .iter()
        .zip(labels)
        .filter(|(_, l)| **l)
        .map(|(r, _)| r)
        .sum();
    (rank_sum - pos * (pos + 1.0) / 2.0) / (pos * neg)
}

/// Average precision of `scores` for `labels` (higher score = more likely
/// positive): the precision at each positive's rank, averaged over the
/// positives, with tied scores taken as one step (every member of a tie
/// gets the precision at the tie's end). NaN without positives.
pub fn average_precision(scores: &[f32], labels: &[bool]) -> f64 {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| {
        scores[b]
            .partial_cmp(&scores[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let pos = labels.iter().filter(|l| **l).count();
    if pos == 0 {
        return f64::NAN;
    }
    let (mut seen, mut hits, mut sum) = (0usize, 0usize, 0.0f64);
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && scores[idx[j + 1]] == scores[idx[i]] {
            j += 1;
        }
        let group_hits = (i..=j).filter(|&k| labels[idx[k]]).count();
        seen += j - i + 1;
        hits += group_hits;
        sum += group_hits as f64 * hits as f64 / seen as f64;
        i = j + 1;
    }
    sum / pos as f64
}

/// Fraction of unknown voxels within ±2 voxels of each point (a non-learned baseline).
pub fn unknown_neighbourhood(map: &CpuVoxelMap, positions: &[Vec3]) -> Vec<f32> {
    positions
        .iter()
        .map(|p| {
            let Some(v) = map.voxel_at(*p) else {
                return 1.0;
            };
            let mut unknown = 0;
            for dz in -2..=2 {
                for dy in -2..=2 {
                    for dx in -2..=2 {
                        unknown +=
                            (map.state(v + IVec3::new(dx, dy, dz)) == VoxelState::Unknown) as u32;
                    }
                }
            }
            unknown as f32 / 125.0
        })
        .collect()
}

/// Sparsity baseline: 1 / (number of points within `radius` of each point).
pub fn sparsity(positions: &[Vec3], radius: f32) -> Vec<f32> {
    let arr: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    arr.iter()
        .map(|p| {
            let n = tree
                .query(p)
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .execute()
                .len();
            1.0 / n.max(1) as f32
        })
        .collect()
}

/// Mean distance from each of `points` to the nearest of `targets`, metres.
pub fn mean_distance_to(targets: &[Vec3], points: &[Vec3]) -> f64 {
    if targets.is_empty() || points.is_empty() {
        return f64::NAN;
    }
    let arr: Vec<[f32; 3]> = targets.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    let sum: f64 = points
        .iter()
        .map(|p| {
            let d2 = tree
                .query(&p.to_array())
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute()
                .distance;
            f64::from(d2).sqrt()
        })
        .sum();
    sum / points.len() as f64
}

/// Labels P̃ points within 0.15 m of GT surface samples that no point of
/// the observed map covers, from their [`nearest_unobserved`]. The observed
/// map is P̃ itself on clean depth; on noisy depth it is the P̃ of clean
/// frames from the same poses, so that "unseen" means no ray hit it, not
/// that noise moved its points more than 5 cm.
pub fn near_unobserved_labels(nearest: &[Option<(f32, Vec3)>]) -> Vec<bool> {
    nearest
        .iter()
        .map(|q| q.is_some_and(|(d2, _)| d2 <= 0.15 * 0.15))
        .collect()
}

/// Per point of `positions`, the squared distance (m²) and the offset
/// (metres) to the nearest GT surface sample that no point of `observed`
/// covers (within 5 cm) (`None`: the map has seen all of the ground truth).
pub fn nearest_unobserved(
    gt: &GroundTruth,
    observed: &[Vec3],
    positions: &[Vec3],
) -> Vec<Option<(f32, Vec3)>> {
    let unobserved = crate::sim::ground_truth::unseen_samples(&gt.surface_points, observed, 0.05);
    if unobserved.is_empty() {
        return vec![None; positions.len()];
    }
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&unobserved).expect("non-empty");
    positions
        .iter()
        .map(|p| {
            let nn = tree
                .query(&p.to_array())
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute();
            let q = Vec3::from_array(unobserved[nn.item as usize]);
            Some((nn.distance, q - *p))
        })
        .collect()
}

/// How far behind the seen side a positive's nearest unseen surface must
/// lie to count as behind it, metres (more than the 5 cm voxel's half).
pub const BEHIND_SURFACE_M: f32 = 0.03;

/// Which positives are positive only through surface *behind* them: the
/// nearest unseen GT sample lies more than [`BEHIND_SURFACE_M`] behind the
/// point as seen from where it was observed (the far face of a 10 cm
/// interior wall or of a cabinet panel). No view of this side shows that
/// surface, and nothing in the local shape of the seen side says whether
/// it has been seen, so a shape prior cannot be expected to find these.
pub fn behind_surface(
    points: &[SurfacePoint],
    labels: &[bool],
    nearest: &[Option<(f32, Vec3)>],
) -> Vec<bool> {
    points
        .iter()
        .zip(labels)
        .zip(nearest)
        .map(|((p, &label), q)| {
            label && q.is_some_and(|(_, q)| q.dot(p.view_dir()) < -BEHIND_SURFACE_M)
        })
        .collect()
}

/// The partial map of `scene` seen from `world_from_camera` poses with the
/// job's camera and map settings, on depth with `noise` (`None`: clean).
fn observe(
    ctx: &GpuContext,
    scene: &Scene,
    job: &AnomalyJob,
    noise: Option<(crate::sim::noise::DepthNoise, u64)>,
    world_from_camera: &[glam::Mat4],
) -> Result<GpuVoxelMap> {
    let camera = SimCamera::new(ctx, scene, noise)?;
    let mut map = GpuVoxelMap::new(ctx, job.map)?;
    let frames = camera.capture_batch(ctx, &job.intrinsics, world_from_camera)?;
    for f in &frames {
        map.integrate_frames(ctx, std::slice::from_ref(f), true)?;
    }
    Ok(map)
}

/// The values of `v` whose `dropped` flag is not set, in order.
fn without<T: Copy>(v: &[T], dropped: &[bool]) -> Vec<T> {
    v.iter()
        .zip(dropped)
        .filter(|(_, d)| !**d)
        .map(|(x, _)| *x)
        .collect()
}

/// Runs the job; writes `anomaly.ply`, `anomaly_view_NNN.png`, with
/// `evaluate` `evaluation.ply` and `evaluation_view_NNN.png`
/// ([`outcome_colors`]), optionally
/// `features_pca.ply` and `features_pca_view_NNN.png`, and `scores.json`
/// into `out_dir`.
pub fn anomalies(
    ctx: &GpuContext,
    scene: &Scene,
    scorer: &mut AnomalyScorer,
    job: &AnomalyJob,
) -> Result<AnomalySummary> {
    // Before the map is built: a bad level should not cost the views.
    if let Some(level) = job.pca_level {
        check_level(scorer, level)?;
    }
    let poses = if job.poses.is_empty() {
        partial_views(scene, job.spin)
    } else {
        job.poses.clone()
    };
    let matrices: Vec<_> = poses.iter().map(|p| p.world_from_camera()).collect();
    let map = observe(ctx, scene, job, job.noise, &matrices)?;
    let points = job.surface.apply(map.mirror.surface_points(), &map.mirror);
    let scores = scorer.score(&points)?;
    let views: Vec<_> = matrices.iter().map(|m| (*m, job.intrinsics)).collect();
    write_anomaly_outputs(
        scorer,
        &points,
        &scores.score,
        &views,
        job.pca_level,
        job.map.voxel_size_m,
        &job.out_dir,
    )?;
    let auroc = if job.evaluate {
        let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
        let gt = GroundTruth::build(scene, job.map.voxel_size_m, job.seed)?;
        let observed = match job.noise {
            None => positions.clone(),
            Some(_) => observe(ctx, scene, job, None, &matrices)?
                .mirror
                .surface_points()
                .iter()
                .map(|p| p.position)
                .collect(),
        };
        let nearest = nearest_unobserved(&gt, &observed, &positions);
        let labels = near_unobserved_labels(&nearest);
        let behind = behind_surface(&points, &labels, &nearest);
        let outcome = outcome_colors(&scores.score, &labels, &behind);
        write_points_ply(
            &job.out_dir.join("evaluation.ply"),
            &positions,
            Some(&outcome),
        )?;
        splat_into_views(
            "evaluation",
            &positions,
            &outcome,
            &views,
            job.map.voxel_size_m,
            &job.out_dir,
        )?;
        let unknown = unknown_neighbourhood(&map.mirror, &positions);
        let sparse = sparsity(&positions, 0.15);
        crate::export::write_atomic(
            &job.out_dir.join("evaluation_points.csv"),
            evaluation_points_csv(&EvaluatedPoints {
                positions: &positions,
                score: &scores.score,
                raw_delta_m: &scores.raw,
                unknown: &unknown,
                sparsity: &sparse,
                labels: &labels,
                behind: &behind,
            })
            .as_bytes(),
        )?;
        let delta_net = auroc(&scores.score, &labels);
        let smoothed = scorer.config.smooth_radius_m.map(|r| DetectorValues {
            delta_net,
            unknown_neighbourhood: auroc(&smooth_over_neighbours(&positions, &unknown, r), &labels),
            sparsity: auroc(&smooth_over_neighbours(&positions, &sparse, r), &labels),
        });
        Some(AurocReport {
            positives: labels.iter().filter(|l| **l).count(),
            negatives: labels.iter().filter(|l| !**l).count(),
            free_space: scene.free_space,
            delta_net,
            unknown_neighbourhood: auroc(&unknown, &labels),
            sparsity: auroc(&sparse, &labels),
            map_to_surface_mean_m: mean_distance_to(&gt.surface_points, &positions),
            positives_behind_surface: behind.iter().filter(|b| **b).count(),
            without_behind: {
                let kept_labels = without(&labels, &behind);
                DetectorValues {
                    delta_net: auroc(&without(&scores.score, &behind), &kept_labels),
                    unknown_neighbourhood: auroc(&without(&unknown, &behind), &kept_labels),
                    sparsity: auroc(&without(&sparse, &behind), &kept_labels),
                }
            },
            average_precision: DetectorValues {
                delta_net: average_precision(&scores.score, &labels),
                unknown_neighbourhood: average_precision(&unknown, &labels),
                sparsity: average_precision(&sparse, &labels),
            },
            smoothed,
        })
    } else {
        None
    };
    let summary = AnomalySummary::of(scene.name.clone(), poses.len(), &scores, auroc, scorer);
    let summary = AnomalySummary {
        noisy_depth: job.noise.is_some(),
        ..summary
    };
    crate::export::write_atomic(
        &job.out_dir.join("scores.json"),
        &serde_json::to_vec_pretty(&summary).expect("json"),
    )?;
    Ok(summary)
}

impl AnomalySummary {
    /// The summary of `scores` over the P̃ of `frames` frames of `source`
    /// (clean depth; set `noisy_depth` after).
    pub fn of(
        source: String,
        frames: usize,
        scores: &crate::anomaly::chunks::AnomalyScores,
        auroc: Option<AurocReport>,
        scorer: &AnomalyScorer,
    ) -> Self {
        let n = scores.raw.len().max(1) as f32;
        AnomalySummary {
            scene: source,
            frames,
            noisy_depth: false,
            points: scores.raw.len(),
            chunks: scores.chunks,
            raw_delta_max_m: scores.raw.iter().copied().fold(0.0, f32::max),
            raw_delta_mean_m: scores.raw.iter().sum::<f32>() / n,
            anomalous_fraction: scores.score.iter().filter(|s| **s > 0.5).count() as f32 / n,
            auroc,
            model: scorer.meta.recipe.clone(),
            networks: scorer.networks(),
        }
    }
}

/// One value per P̃ point of an evaluation, in P̃'s order.
pub struct EvaluatedPoints<'a> {
    /// World frame, metres.
    pub positions: &'a [Vec3],
    /// The policy's score s in [0, 1] (after `--combine` and normalisation).
    pub score: &'a [f32],
    /// |Δ| before normalisation, metres.
    pub raw_delta_m: &'a [f32],
    /// [`unknown_neighbourhood`].
    pub unknown: &'a [f32],
    /// [`sparsity`] at 0.15 m.
    pub sparsity: &'a [f32],
    /// Within 0.15 m of unseen GT surface ([`near_unobserved_labels`]).
    pub labels: &'a [bool],
    /// Positive only through surface behind it ([`behind_surface`]).
    pub behind: &'a [bool],
}

/// Header of `evaluation_points.csv`.
pub const EVALUATION_POINTS_HEADER: &str =
    "x,y,z,score,raw_delta_m,unknown_neighbourhood,sparsity,positive,behind";

/// `evaluation_points.csv`: one row per P̃ point with every detector's value
/// and the labels, so other scores, fusions or metrics can be computed from
/// an evaluation without running it again (positions in the world frame,
/// metres; `positive` and `behind` are 0 or 1).
pub fn evaluation_points_csv(p: &EvaluatedPoints) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(64 * (p.positions.len() + 1));
    out.push_str(EVALUATION_POINTS_HEADER);
    out.push('\n');
    for i in 0..p.positions.len() {
        let x = p.positions[i];
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{}",
            x.x,
            x.y,
            x.z,
            p.score[i],
            p.raw_delta_m[i],
            p.unknown[i],
            p.sparsity[i],
            p.labels[i] as u8,
            p.behind[i] as u8
        )
        .expect("writing to a String");
    }
    out
}

/// Writes `NAME_view_NNN.png`: `positions` coloured `colors`, splatted into
/// each of `views` (`world_from_camera` and intrinsics).
fn splat_into_views(
    name: &str,
    positions: &[Vec3],
    colors: &[[u8; 3]],
    views: &[(glam::Mat4, Intrinsics)],
    voxel_size_m: f32,
    out_dir: &std::path::Path,
) -> Result<()> {
    for (i, (world_from_camera, k)) in views.iter().enumerate() {
        let path = out_dir.join(format!("{name}_view_{i:03}.png"));
        write_splat_png(&path, positions, colors, world_from_camera, k, voxel_size_m)?;
    }
    Ok(())
}

/// Colour of a point the evaluation got right as unseen-adjacent (green).
pub const FOUND: [u8; 3] = [40, 200, 60];
/// Colour of a positive the score missed (red).
pub const MISSED: [u8; 3] = [230, 30, 30];
/// Colour of a missed positive that is positive only through surface
/// behind it ([`behind_surface`], purple).
pub const MISSED_BEHIND: [u8; 3] = [150, 60, 220];
/// Colour of a negative the score flagged (orange).
pub const FALSE_ALARM: [u8; 3] = [255, 170, 0];
/// Colour of a negative left unflagged (grey).
pub const QUIET: [u8; 3] = [150, 150, 150];

/// What the evaluation's detector gets right and wrong, per point: the
/// points with the largest scores, as many as there are positives, count
/// as flagged (the threshold at which recall equals precision; ties broken
/// by point order), and each point is coloured [`FOUND`], [`MISSED`]
/// ([`MISSED_BEHIND`] where `behind`), [`FALSE_ALARM`] or [`QUIET`]. Shows
/// where a detector's AUROC is lost.
pub fn outcome_colors(score: &[f32], labels: &[bool], behind: &[bool]) -> Vec<[u8; 3]> {
    let positives = labels.iter().filter(|l| **l).count();
    let mut order: Vec<usize> = (0..score.len()).collect();
    order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
    let mut flagged = vec![false; score.len()];
    for &i in &order[..positives] {
        flagged[i] = true;
    }
    labels
        .iter()
        .zip(&flagged)
        .zip(behind)
        .map(|((&label, &flag), &behind)| match (label, flag) {
            (true, true) => FOUND,
            (true, false) if behind => MISSED_BEHIND,
            (true, false) => MISSED,
            (false, true) => FALSE_ALARM,
            (false, false) => QUIET,
        })
        .collect()
}

/// Writes `anomaly.ply` (P̃ coloured by score), `anomaly_view_NNN.png`
/// (P̃ splatted into each of `views`: `world_from_camera` and intrinsics)
/// and, with `pca_level`, `features_pca.ply` and `features_pca_view_NNN.png`
/// (the same views coloured by the encoder features' principal components,
/// as the paper's figure shows them).
pub fn write_anomaly_outputs(
    scorer: &mut AnomalyScorer,
    points: &[SurfacePoint],
    score: &[f32],
    views: &[(glam::Mat4, Intrinsics)],
    pca_level: Option<usize>,
    voxel_size_m: f32,
    out_dir: &std::path::Path,
) -> Result<()> {
    let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
    let splat_views = |name: &str, colors: &[[u8; 3]]| {
        splat_into_views(name, &positions, colors, views, voxel_size_m, out_dir)
    };
    let colors: Vec<[u8; 3]> = score.iter().map(|s| turbo(*s)).collect();
    write_points_ply(&out_dir.join("anomaly.ply"), &positions, Some(&colors))?;
    splat_views("anomaly", &colors)?;
    if let Some(level) = pca_level {
        let feats = encoder_features(scorer, points, level)?;
        let rgb = pca_rgb(&feats);
        write_points_ply(&out_dir.join("features_pca.ply"), &positions, Some(&rgb))?;
        splat_views("features_pca", &rgb)?;
    }
    Ok(())
}

/// `scage anomalies --frames`: scores the P̃ of a map built from a sensor log
/// (`surface`-filtered) and writes the anomaly outputs, the images splatted
/// into the log's own camera views `view_frames` (frame indices).
pub fn log_anomalies(
    map: &GpuVoxelMap,
    source: &dyn crate::logs::FrameSource,
    view_frames: &[usize],
    scorer: &mut AnomalyScorer,
    surface: &crate::map::surface_filter::SurfaceFilter,
    pca_level: Option<usize>,
    out_dir: &std::path::Path,
) -> Result<AnomalySummary> {
    let points = surface.apply(map.mirror.surface_points(), &map.mirror);
    let scores = scorer.score(&points)?;
    let views = view_frames
        .iter()
        .map(|&i| {
            let f = source.frame(i)?;
            Ok((f.world_from_sensor(), f.view_intrinsics()))
        })
        .collect::<Result<Vec<_>>>()?;
    let voxel = map.mirror.voxel_size();
    write_anomaly_outputs(
        scorer,
        &points,
        &scores.score,
        &views,
        pca_level,
        voxel,
        out_dir,
    )?;
    let summary = AnomalySummary::of(
        source.describe(),
        map.mirror.frames as usize,
        &scores,
        None,
        scorer,
    );
    crate::export::write_atomic(
        &out_dir.join("scores.json"),
        &serde_json::to_vec_pretty(&summary).expect("json"),
    )?;
    Ok(summary)
}
