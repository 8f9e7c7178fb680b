//! The bench report (`report.md`, `report.csv`, `pairs.csv`, `report.json`,
//! `plots/*.png`), rebuilt from `episodes/` after every finished episode.
//!
//! - **Cells**: per scene and policy (and "overall"), mean ± std over starts
//!   × runs of final coverage and Chamfer, the area under the coverage curve,
//!   the steps to reach 50/75/90/95 % coverage, path length and compute
//!   seconds per step per stage.
//! - **Paired differences** ([`super::stats`]): every pair of policies on
//!   the episodes both ran (same scene, start and seed), per scene and over
//!   the suite, with a 95 % bootstrap interval and wins/ties/losses.
//! - **Bold** marks a best value only when it is significantly better than
//!   every other policy of its row (each paired interval excludes 0).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::stats::{Better, PairedDiff, coverage_auc, paired_bootstrap, steps_to_reach};
use super::{EpisodeFailure, read_episodes, read_failures};
use crate::episode::{EpisodeResult, StageTimes};
use crate::error::Result;
use crate::export::write_atomic;
use crate::policy::PolicyKind;
use crate::policy::registry::PolicySpec;

/// Coverage levels of the milestone columns (FrontierNet's evaluation).
pub const MILESTONES: [f64; 4] = [0.50, 0.75, 0.90, 0.95];

/// Differences below these count as ties in wins/ties/losses: coverage and
/// AUC in percentage points, Chamfer in ×10⁻³ m² (set by hand, not tuned).
const TIE_PP: f64 = 0.1;
const TIE_CHAMFER_E3: f64 = 0.1;

/// Mean and (sample) standard deviation.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// Steps to one coverage level over a cell's episodes.
#[derive(Clone, Debug, Serialize)]
pub struct Milestone {
    pub coverage_pct: f64,
    /// Episodes that reached it.
    pub reached: usize,
    /// Mean steps over the episodes that reached it (NaN when none did).
    pub steps_mean: f64,
}

/// One cell of the report.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub episodes: usize,
    pub coverage_pct_mean: f64,
    pub coverage_pct_std: f64,
    pub chamfer_e3_mean: f64,
    pub chamfer_e3_std: f64,
    /// Area under the coverage-vs-step curve, % ([`coverage_auc`]); NaN
    /// when no episode recorded its curve.
    pub auc_pct_mean: f64,
    pub auc_pct_std: f64,
    /// Final correct coverage, % ([`EpisodeResult::correct_coverage`]),
    /// mean over the episodes that recorded it; NaN when none did.
    pub correct_coverage_pct_mean: f64,
    pub milestones: Vec<Milestone>,
    pub path_length_m_mean: f64,
    pub steps_mean: f64,
    pub steps_per_s_mean: f64,
    /// Compute seconds per step per stage (total over the cell's episodes ÷ their steps).
    pub seconds_per_step: StageTimes,
}

/// Policy `a` against policy `b` on the episodes both ran.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// A scene, or "overall".
    pub scene: String,
    pub a: String,
    pub b: String,
    /// Final coverage, percentage points.
    pub coverage_pp: PairedDiff,
    /// Final Chamfer ×10⁻³ (lower is better).
    pub chamfer_e3: Option<PairedDiff>,
    /// Area under the coverage curve, percentage points.
    pub auc_pp: Option<PairedDiff>,
    /// Final correct coverage, percentage points, over the pairs whose
    /// episodes both recorded it.
    pub correct_coverage_pp: Option<PairedDiff>,
}

/// The aggregated report: scene → policy → cell, plus "overall", and the
/// paired comparisons.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub policies: Vec<String>,
    pub scenes: Vec<String>,
    pub cells: BTreeMap<String, BTreeMap<String, Cell>>,
    pub pairs: Vec<Comparison>,
}

fn auc_pct(r: &EpisodeResult) -> f64 {
    100.0 * coverage_auc(&r.coverage_curve, r.step_budget)
}

fn mean_of(v: impl Iterator<Item = f64>) -> f64 {
    mean_std(&v.collect::<Vec<_>>()).0
}

fn cell(results: &[&EpisodeResult]) -> Cell {
    let cov: Vec<f64> = results.iter().map(|r| 100.0 * r.coverage).collect();
    let ch: Vec<f64> = results.iter().map(|r| r.surface.chamfer_e3).collect();
    let auc: Vec<f64> = results
        .iter()
        .map(|r| auc_pct(r))
        .filter(|a| a.is_finite())
        .collect();
    let (cm, cs) = mean_std(&cov);
    let (hm, hs) = mean_std(&ch);
    let (am, asd) = mean_std(&auc);
    let milestones = MILESTONES
        .iter()
        .map(|&level| {
            let steps: Vec<f64> = results
                .iter()
                .filter_map(|r| steps_to_reach(&r.coverage_curve, level))
                .map(f64::from)
                .collect();
            Milestone {
                coverage_pct: 100.0 * level,
                reached: steps.len(),
                steps_mean: mean_std(&steps).0,
            }
        })
        .collect();
    let steps: f64 = results.iter().map(|r| r.steps as f64).sum::<f64>().max(1.0);
    let per_step =
        |f: fn(&StageTimes) -> f64| results.iter().map(|r| f(&r.timing)).sum::<f64>() / steps;
    Cell {
        episodes: results.len(),
        coverage_pct_mean: cm,
        coverage_pct_std: cs,
        chamfer_e3_mean: hm,
        chamfer_e3_std: hs,
        auc_pct_mean: am,
        auc_pct_std: asd,
        correct_coverage_pct_mean: mean_of(
            results
                .iter()
                .filter_map(|r| r.correct_coverage)
                .map(|c| 100.0 * c),
        ),
        milestones,
        path_length_m_mean: mean_of(results.iter().map(|r| r.path_length_m as f64)),
        steps_mean: mean_of(results.iter().map(|r| r.steps as f64)),
        steps_per_s_mean: mean_of(results.iter().map(|r| r.steps_per_s)),
        seconds_per_step: StageTimes {
            render: per_step(|t| t.render),
            integrate: per_step(|t| t.integrate),
            anomaly: per_step(|t| t.anomaly),
            views: per_step(|t| t.views),
            gain: per_step(|t| t.gain),
            planning: per_step(|t| t.planning),
            metrics: per_step(|t| t.metrics),
        },
    }
}

/// The episode's pairing key: the same scene, start and seed (the seed
/// encodes the run) for every policy.
type PairKey = (String, usize, u64);

fn pair_key(r: &EpisodeResult) -> PairKey {
    (r.scene.clone(), r.start, r.seed)
}

/// Compares `a` with `b` on the episodes both ran among `episodes`.
pub(super) fn compare(
    episodes: &[&EpisodeResult],
    scene: &str,
    a: &str,
    b: &str,
    seed: u64,
) -> Option<Comparison> {
    let of = |p: &str| -> BTreeMap<PairKey, &EpisodeResult> {
        episodes
            .iter()
            .filter(|e| e.policy == p)
            .map(|e| (pair_key(e), *e))
            .collect()
    };
    let (ea, eb) = (of(a), of(b));
    let both: Vec<(&EpisodeResult, &EpisodeResult)> = ea
        .iter()
        .filter_map(|(k, x)| eb.get(k).map(|y| (*x, *y)))
        .collect();
    let metric = |f: fn(&EpisodeResult) -> f64, better, tie| {
        let xa: Vec<f64> = both.iter().map(|(x, _)| f(x)).collect();
        let xb: Vec<f64> = both.iter().map(|(_, y)| f(y)).collect();
        paired_bootstrap(&xa, &xb, better, tie, seed)
    };
    Some(Comparison {
        scene: scene.to_string(),
        a: a.to_string(),
        b: b.to_string(),
        coverage_pp: metric(|r| 100.0 * r.coverage, Better::Higher, TIE_PP)?,
        chamfer_e3: metric(|r| r.surface.chamfer_e3, Better::Lower, TIE_CHAMFER_E3),
        auc_pp: metric(auc_pct, Better::Higher, TIE_PP),
        correct_coverage_pp: {
            let (xa, xb): (Vec<f64>, Vec<f64>) = both
                .iter()
                .filter_map(|(x, y)| {
                    Some((100.0 * x.correct_coverage?, 100.0 * y.correct_coverage?))
                })
                .unzip();
            paired_bootstrap(&xa, &xb, Better::Higher, TIE_PP, seed)
        },
    })
}

/// The distinct values of `field` over `episodes`, in first-seen order
/// (the order of the tables' rows and columns).
pub(super) fn first_seen(
    episodes: &[EpisodeResult],
    field: impl Fn(&EpisodeResult) -> &String,
) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for e in episodes {
        if !out.contains(field(e)) {
            out.push(field(e).clone());
        }
    }
    out
}

/// The episodes of `scene`; "overall" takes them all.
pub(super) fn of_scene<'e>(episodes: &'e [EpisodeResult], scene: &str) -> Vec<&'e EpisodeResult> {
    episodes
        .iter()
        .filter(|e| scene == "overall" || e.scene == scene)
        .collect()
}

/// Aggregates episodes per scene and policy (and overall), and compares
/// every pair of policies per scene and overall.
pub fn report(episodes: &[EpisodeResult]) -> Report {
    let policies = first_seen(episodes, |e| &e.policy);
    let scenes = first_seen(episodes, |e| &e.scene);
    let mut cells: BTreeMap<String, BTreeMap<String, Cell>> = BTreeMap::new();
    let mut pairs = Vec::new();
    for (si, s) in std::iter::once("overall")
        .chain(scenes.iter().map(String::as_str))
        .enumerate()
    {
        let in_scene = of_scene(episodes, s);
        let row = cells.entry(s.to_string()).or_default();
        for p in &policies {
            let rs: Vec<&EpisodeResult> = in_scene
                .iter()
                .copied()
                .filter(|e| &e.policy == p)
                .collect();
            if !rs.is_empty() {
                row.insert(p.clone(), cell(&rs));
            }
        }
        for (i, a) in policies.iter().enumerate() {
            for (j, b) in policies.iter().enumerate().skip(i + 1) {
                // A fixed seed per comparison: the report is reproducible.
                let seed = ((si as u64) << 32) ^ ((i as u64) << 16) ^ j as u64;
                pairs.extend(compare(&in_scene, s, a, b, seed));
            }
        }
    }
    Report {
        policies,
        scenes,
        cells,
        pairs,
    }
}

impl PairedDiff {
    /// The same comparison seen from B's side.
    pub fn flipped(&self) -> PairedDiff {
        PairedDiff {
            n: self.n,
            mean: -self.mean,
            ci_low: -self.ci_high,
            ci_high: -self.ci_low,
            wins: self.losses,
            ties: self.ties,
            losses: self.wins,
        }
    }
}

impl Report {
    /// `a` − `b` on `scene` for the metric `pick` chooses, from either side.
    pub fn diff(
        &self,
        scene: &str,
        a: &str,
        b: &str,
        pick: fn(&Comparison) -> Option<PairedDiff>,
    ) -> Option<PairedDiff> {
        self.pairs.iter().find_map(|c| {
            if c.scene != scene {
                None
            } else if c.a == a && c.b == b {
                pick(c)
            } else if c.a == b && c.b == a {
                pick(c).map(|d| d.flipped())
            } else {
                None
            }
        })
    }

    /// The policy of `policies` with the best mean of a metric on `scene`,
    /// when it is significantly better than each other one there.
    fn significant_best(
        &self,
        scene: &str,
        policies: &[String],
        value: fn(&Cell) -> f64,
        better: Better,
        pick: fn(&Comparison) -> Option<PairedDiff>,
    ) -> Option<String> {
        let row = self.cells.get(scene)?;
        let present: Vec<&String> = policies.iter().filter(|p| row.contains_key(*p)).collect();
        let best = present
            .iter()
            .copied()
            .filter(|p| value(&row[*p]).is_finite())
            .min_by(|x, y| {
                let (vx, vy) = (value(&row[*x]), value(&row[*y]));
                match better {
                    Better::Higher => vy.total_cmp(&vx),
                    Better::Lower => vx.total_cmp(&vy),
                }
            })?;
        let all = present.iter().filter(|p| **p != best).all(|other| {
            self.diff(scene, best, other, pick)
                .is_some_and(|d| d.a_better(better))
        });
        (all && present.len() > 1).then(|| best.clone())
    }
}

fn bold(v: String, b: bool) -> String {
    if b { format!("**{v}**") } else { v }
}

/// The table's rows: overall first, then the scenes.
fn rows(report: &Report) -> impl Iterator<Item = &str> {
    std::iter::once("overall").chain(report.scenes.iter().map(String::as_str))
}

pub(super) fn row_name(scene: &str) -> String {
    if scene == "overall" {
        "**overall**".to_string()
    } else {
        scene.to_string()
    }
}

/// Markdown table: coverage %, Chamfer ×10⁻³ and AUC % (mean ± std) per
/// scene; a best value in bold only when significantly better than every
/// other policy of the row.
pub fn markdown(report: &Report, policies: &[String], title: &str) -> String {
    let mut s = format!("### {title}\n\n| scene |");
    for p in policies {
        s.push_str(&format!(
            " {p} coverage % | {p} Chamfer ×10⁻³ | {p} AUC % |"
        ));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|---|---|".repeat(policies.len()));
    s.push('\n');
    for scene in rows(report) {
        let Some(row) = report.cells.get(scene) else {
            continue;
        };
        let best_cov = report.significant_best(
            scene,
            policies,
            |c| c.coverage_pct_mean,
            Better::Higher,
            |c| Some(c.coverage_pp),
        );
        let best_ch = report.significant_best(
            scene,
            policies,
            |c| c.chamfer_e3_mean,
            Better::Lower,
            |c| c.chamfer_e3,
        );
        let best_auc = report.significant_best(
            scene,
            policies,
            |c| c.auc_pct_mean,
            Better::Higher,
            |c| c.auc_pp,
        );
        s.push_str(&format!("| {} |", row_name(scene)));
        for p in policies {
            match row.get(p) {
                Some(c) => {
                    let is = |b: &Option<String>| b.as_deref() == Some(p.as_str());
                    let cov = format!("{:.1} ± {:.1}", c.coverage_pct_mean, c.coverage_pct_std);
                    let ch = format!("{:.2} ± {:.2}", c.chamfer_e3_mean, c.chamfer_e3_std);
                    let auc = if c.auc_pct_mean.is_finite() {
                        format!("{:.1} ± {:.1}", c.auc_pct_mean, c.auc_pct_std)
                    } else {
                        "–".to_string()
                    };
                    s.push_str(&format!(
                        " {} | {} | {} |",
                        bold(cov, is(&best_cov)),
                        bold(ch, is(&best_ch)),
                        bold(auc, is(&best_auc))
                    ));
                }
                None => s.push_str(" – | – | – |"),
            }
        }
        s.push('\n');
    }
    s.push_str(
        "\nmean ± std over starts × runs; **bold**: best, and better than every other \
         policy of the row with a paired 95 % bootstrap interval that excludes 0 \
         (no bold: no significant best).\n",
    );
    s
}

pub(super) fn diff_cell(d: Option<PairedDiff>, better: Better, digits: usize) -> (String, String) {
    match d {
        None => ("–".into(), "–".into()),
        Some(d) => {
            let v = format!(
                "{:+.*} [{:+.*}, {:+.*}]",
                digits, d.mean, digits, d.ci_low, digits, d.ci_high
            );
            let v = if d.significant() {
                let who = if d.a_better(better) { "A" } else { "B" };
                format!("**{v}** ({who})")
            } else {
                v
            };
            (v, format!("{}/{}/{}", d.wins, d.ties, d.losses))
        }
    }
}

/// The paired-difference table for the comparisons `keep` accepts.
pub fn pairs_markdown(report: &Report, keep: impl Fn(&Comparison) -> bool, title: &str) -> String {
    let mut s = format!(
        "### {title}\n\n| scene | A − B | n | Δ coverage pp [95 % CI] | W/T/L | Δ Chamfer ×10⁻³ | W/T/L | Δ AUC pp | W/T/L |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    );
    for scene in rows(report) {
        for c in report.pairs.iter().filter(|c| c.scene == scene && keep(c)) {
            let (cov, cov_w) = diff_cell(Some(c.coverage_pp), Better::Higher, 1);
            let (ch, ch_w) = diff_cell(c.chamfer_e3, Better::Lower, 2);
            let (auc, auc_w) = diff_cell(c.auc_pp, Better::Higher, 1);
            s.push_str(&format!(
                "| {} | {} − {} | {} | {cov} | {cov_w} | {ch} | {ch_w} | {auc} | {auc_w} |\n",
                row_name(scene),
                c.a,
                c.b,
                c.coverage_pp.n
            ));
        }
    }
    s.push_str(
        "\nPaired over the episodes both policies ran (same scene, start, seed); interval: \
         95 % percentile bootstrap of the mean difference (10 000 resamples); **bold** with \
         the better side when the interval excludes 0 and n ≥ 6 (with fewer pairs the bootstrap \
         excludes 0 whenever A wins every pair, which a sign test would not call significant). \
         W/T/L: episodes where A is better / within 0.1 (pp or ×10⁻³) / worse.\n",
    );
    s
}

/// Correct coverage per scene and policy, and its paired differences
/// overall; empty when no episode recorded it (episodes from before it was).
fn correct_coverage_markdown(report: &Report, policies: &[String]) -> String {
    let recorded = |c: &Cell| c.correct_coverage_pct_mean.is_finite();
    if !report.cells.values().flat_map(|r| r.values()).any(recorded) {
        return String::new();
    }
    let mut s = String::from(
        "### Correct coverage (%: GT free space the map holds free, or occupied next to a GT surface)\n\n| scene |",
    );
    for p in policies {
        s.push_str(&format!(" {p} |"));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(policies.len()));
    s.push('\n');
    for scene in rows(report) {
        let Some(row) = report.cells.get(scene) else {
            continue;
        };
        s.push_str(&format!("| {} |", row_name(scene)));
        for p in policies {
            let v = row.get(p).map_or(f64::NAN, |c| c.correct_coverage_pct_mean);
            s.push_str(&format!(" {} |", fmt_or_dash(v, 1)));
        }
        s.push('\n');
    }
    s.push_str(
        "\nCoverage counts every observed voxel, so the occupied voxels that depth \
         noise scatters into free space count as seen; correct coverage leaves them \
         out. On exact depth the two are close.\n\n\
         | A − B (overall) | n | Δ correct coverage pp [95 % CI] | W/T/L |\n|---|---|---|---|\n",
    );
    for c in report
        .pairs
        .iter()
        .filter(|c| c.scene == "overall" && policies.contains(&c.a) && policies.contains(&c.b))
    {
        if let Some(d) = c.correct_coverage_pp {
            let (v, w) = diff_cell(Some(d), Better::Higher, 1);
            s.push_str(&format!("| {} − {} | {} | {v} | {w} |\n", c.a, c.b, d.n));
        }
    }
    s
}

fn fmt_or_dash(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

/// Heading of the last `report.md` section: compute seconds per step, the
/// only wall-clock (run-to-run varying) numbers of the report. Everything
/// before it is a function of the episode results alone, so a resumed or
/// sharded bench reproduces it exactly ([`results_part`]).
pub const COMPUTE_HEADING: &str =
    "### Compute per step (wall-clock seconds; varies from run to run)";

/// The part of a `report.md` before [`COMPUTE_HEADING`]: the results.
pub fn results_part(report_md: &str) -> &str {
    report_md
        .find(COMPUTE_HEADING)
        .map_or(report_md, |i| &report_md[..i])
}

/// Milestones and path length per scene and policy.
fn milestones_markdown(report: &Report, policies: &[String]) -> String {
    let mut s = String::from(
        "### Steps to coverage milestones and path length\n\n\
         | scene | policy | steps to 50 % | 75 % | 90 % | 95 % | path m |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (scene, p, c) in cells_in_order(report, policies) {
        s.push_str(&format!("| {} | {p} |", row_name(scene)));
        for m in &c.milestones {
            s.push_str(&format!(
                " {} ({}/{}) |",
                fmt_or_dash(m.steps_mean, 0),
                m.reached,
                c.episodes
            ));
        }
        s.push_str(&format!(" {:.1} |\n", c.path_length_m_mean));
    }
    s.push_str(
        "\nsteps to a milestone: mean over the episodes that reached it (reached/episodes).\n",
    );
    s
}

/// Which adapters and CPUs the episodes ran on and which code versions
/// ran them, with episode counts: an episode is reproducible on the same
/// adapter and CPU with the same code (see [`EpisodeResult::ran_on`]), so a
/// bench run in sittings on different machines or versions says so here.
fn ran_on_markdown(eps: &[EpisodeResult]) -> String {
    let line = |label: &str, key: &dyn Fn(&EpisodeResult) -> &str| {
        let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
        for e in eps {
            let k = key(e);
            *counts
                .entry(if k.is_empty() { "not recorded" } else { k })
                .or_default() += 1;
        }
        let parts: Vec<String> = counts
            .iter()
            .map(|(k, n)| format!("{k} ({n} episodes)"))
            .collect();
        format!("\n{label}: {}.\n", parts.join("; "))
    };
    line("Episodes ran on", &|e| &e.ran_on) + &line("Code versions", &|e| &e.code_version)
}

/// The ground truth's free-space rules the episodes were measured under
/// (`scage explore --free-space`, a suite entry's `free_space`), when any
/// is not the default `flood`: coverage under two rules is not comparable.
fn free_space_markdown(eps: &[EpisodeResult]) -> String {
    if eps.iter().all(|e| e.free_space.is_flood()) {
        return String::new();
    }
    let mut counts: BTreeMap<(&str, &str), usize> = BTreeMap::new();
    for e in eps {
        *counts
            .entry((e.scene.as_str(), e.free_space.name()))
            .or_default() += 1;
    }
    let parts: Vec<String> = counts
        .iter()
        .map(|((scene, rule), n)| format!("{scene}: {rule} ({n} episodes)"))
        .collect();
    format!("\nGround-truth free space: {}.\n", parts.join("; "))
}

/// Compute seconds per step per stage, per scene and policy.
fn compute_markdown(report: &Report, policies: &[String]) -> String {
    let mut s = format!(
        "{COMPUTE_HEADING}\n\n\
         | scene | policy | s/step | render | integrate | anomaly | plan (views, gain, RRT*) | metrics |\n\
         |---|---|---|---|---|---|---|---|\n"
    );
    for (scene, p, c) in cells_in_order(report, policies) {
        let t = &c.seconds_per_step;
        let total = t.render + t.integrate + t.anomaly + t.views + t.gain + t.planning + t.metrics;
        s.push_str(&format!(
            "| {} | {p} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            row_name(scene),
            total,
            t.render,
            t.integrate,
            t.anomaly,
            t.views + t.gain + t.planning,
            t.metrics
        ));
    }
    s.push_str("\nseconds per step: total stage time ÷ steps, mean over the cell's episodes.\n");
    s
}

/// The cells of `policies`, scene by scene in report order.
fn cells_in_order<'r>(
    report: &'r Report,
    policies: &'r [String],
) -> impl Iterator<Item = (&'r str, &'r String, &'r Cell)> {
    rows(report).flat_map(move |scene| {
        policies.iter().filter_map(move |p| {
            report
                .cells
                .get(scene)
                .and_then(|row| row.get(p))
                .map(|c| (scene, p, c))
        })
    })
}

/// The `report.md` section listing failed episodes (empty when none).
fn failures_markdown(failures: &[EpisodeFailure]) -> String {
    if failures.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "\n### Failed episodes ({}; not in the tables above; rerun the bench to retry them)\n\n\
         | scene | policy | start | run | error |\n|---|---|---|---|---|\n",
        failures.len()
    );
    for f in failures {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            f.scene,
            f.policy,
            f.start,
            f.run,
            f.error.replace('|', "\\|")
        ));
    }
    s
}

fn pair_csv_fields(d: Option<PairedDiff>) -> String {
    match d {
        Some(d) => format!(
            "{:.4},{:.4},{:.4},{},{},{},{}",
            d.mean,
            d.ci_low,
            d.ci_high,
            d.wins,
            d.ties,
            d.losses,
            d.significant()
        ),
        None => ",,,,,,".into(),
    }
}

/// Writes `report.md`, `report.csv`, `pairs.csv`, `report.json` and the
/// plots (`plots/`) into `out_dir`.
pub fn write_report(out_dir: &Path) -> Result<Report> {
    let eps = read_episodes(out_dir)?;
    let rep = report(&eps);
    // Tables by what each label means (the registry parses it), not by its spelling.
    let spec = |p: &String| PolicySpec::parse(p).ok();
    let main: Vec<String> = rep
        .policies
        .iter()
        .filter(|p| spec(p).is_none_or(|s| !s.is_utility_ablation()))
        .cloned()
        .collect();
    let ablation: Vec<String> = rep
        .policies
        .iter()
        .filter(|p| spec(p).is_some_and(|s| s.kind == PolicyKind::Scage && !s.noisy))
        .cloned()
        .collect();
    let mut md = markdown(
        &rep,
        &main,
        "Coverage, Chamfer and coverage-curve area (mean ± std over starts × runs)",
    );
    let plots = super::plots::write_bench_plots(out_dir, &eps, &main)?;
    if !plots.is_empty() {
        md.push_str("\n### Coverage vs step (mean, band: min–max over starts × runs)\n\n");
        for (title, file) in &plots {
            md.push_str(&format!("![{title}]({file})\n"));
        }
    }
    md.push('\n');
    md.push_str(&pairs_markdown(
        &rep,
        |c| main.contains(&c.a) && main.contains(&c.b),
        "Paired differences (A − B)",
    ));
    md.push('\n');
    md.push_str(&milestones_markdown(&rep, &main));
    let correct = correct_coverage_markdown(&rep, &main);
    if !correct.is_empty() {
        md.push('\n');
        md.push_str(&correct);
    }
    if ablation.len() > 1 {
        md.push('\n');
        md.push_str(&markdown(
            &rep,
            &ablation,
            "Utility ablation (SCAGE variants)",
        ));
        let base = ablation.first().cloned().unwrap_or_default();
        md.push('\n');
        md.push_str(&pairs_markdown(
            &rep,
            |c| {
                (c.a == base && ablation.contains(&c.b)) || (c.b == base && ablation.contains(&c.a))
            },
            "Utility ablation, paired against the first variant",
        ));
    }
    md.push_str(&failures_markdown(&read_failures(out_dir)?));
    md.push_str(&ran_on_markdown(&eps));
    md.push_str(&free_space_markdown(&eps));
    md.push('\n');
    md.push_str(&compute_markdown(&rep, &main));
    write_atomic(&out_dir.join("report.md"), md.as_bytes())?;
    let mut csv = String::from(
        "scene,policy,episodes,coverage_pct_mean,coverage_pct_std,chamfer_e3_mean,chamfer_e3_std,\
         auc_pct_mean,auc_pct_std,steps_to_50,steps_to_75,steps_to_90,steps_to_95,path_length_m_mean,\
         steps_mean,steps_per_s_mean,correct_coverage_pct_mean\n",
    );
    for (scene, row) in &rep.cells {
        for (p, c) in row {
            let m: Vec<String> = c
                .milestones
                .iter()
                .map(|m| fmt_or_dash(m.steps_mean, 1))
                .collect();
            csv.push_str(&format!(
                "{scene},{p},{},{:.3},{:.3},{:.4},{:.4},{:.3},{:.3},{},{:.2},{:.1},{:.3},{}\n",
                c.episodes,
                c.coverage_pct_mean,
                c.coverage_pct_std,
                c.chamfer_e3_mean,
                c.chamfer_e3_std,
                c.auc_pct_mean,
                c.auc_pct_std,
                m.join(",").replace('–', ""),
                c.path_length_m_mean,
                c.steps_mean,
                c.steps_per_s_mean,
                fmt_or_dash(c.correct_coverage_pct_mean, 3).replace('–', "")
            ));
        }
    }
    write_atomic(&out_dir.join("report.csv"), csv.as_bytes())?;
    let mut pairs = String::from(
        "scene,a,b,n,coverage_pp_mean,coverage_pp_ci_low,coverage_pp_ci_high,coverage_wins,coverage_ties,coverage_losses,coverage_significant,\
         chamfer_e3_mean,chamfer_e3_ci_low,chamfer_e3_ci_high,chamfer_wins,chamfer_ties,chamfer_losses,chamfer_significant,\
         auc_pp_mean,auc_pp_ci_low,auc_pp_ci_high,auc_wins,auc_ties,auc_losses,auc_significant,\
         correct_pp_mean,correct_pp_ci_low,correct_pp_ci_high,correct_wins,correct_ties,correct_losses,correct_significant\n",
    );
    for c in &rep.pairs {
        pairs.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            c.scene,
            c.a,
            c.b,
            c.coverage_pp.n,
            pair_csv_fields(Some(c.coverage_pp)),
            pair_csv_fields(c.chamfer_e3),
            pair_csv_fields(c.auc_pp),
            pair_csv_fields(c.correct_coverage_pp)
        ));
    }
    write_atomic(&out_dir.join("pairs.csv"), pairs.as_bytes())?;
    write_atomic(
        &out_dir.join("report.json"),
        &serde_json::to_vec_pretty(&rep).expect("serialisable"),
    )?;
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An episode of `policy` on `scene` from `start` reaching `coverage`
    /// linearly over a 10-step budget.
    fn episode(
        scene: &str,
        policy: &str,
        start: usize,
        coverage: f64,
        chamfer: f64,
    ) -> EpisodeResult {
        let curve: Vec<f32> = (1..=10)
            .map(|k| (coverage * k as f64 / 10.0) as f32)
            .collect();
        let v = serde_json::json!({
            "scene": scene, "policy": policy, "start": start, "seed": 100 + start as u64,
            "steps": 10, "step_budget": 10, "iterations": 3, "coverage": coverage,
            "surface": {"accuracy_m2": 0.0, "completeness_m2": 0.0, "chamfer_m2": chamfer / 1e3,
                        "chamfer_e3": chamfer, "recall_5cm": 0.5, "precision_5cm": 0.5,
                        "reconstruction_points": 10, "gt_points": 10},
            "path_length_m": 4.0, "stop_reason": "step budget", "seconds": 2.0, "steps_per_s": 5.0,
            "timing": {"render": 1.0, "integrate": 0.5, "anomaly": 0.0, "views": 0.0, "gain": 0.0,
                       "planning": 0.2, "metrics": 0.3},
            "coverage_curve": curve,
        });
        serde_json::from_value(v).unwrap()
    }

    fn suite() -> Vec<EpisodeResult> {
        let mut eps = Vec::new();
        for scene in ["s1", "s2"] {
            for start in 0..3 {
                let base = 0.6 + 0.1 * start as f64;
                // A is 5 points better everywhere; C is A ± 1 point, alternating.
                eps.push(episode(scene, "a", start, base + 0.05, 50.0));
                eps.push(episode(scene, "b", start, base, 60.0 + start as f64));
                let jitter = if start % 2 == 0 { 0.01 } else { -0.01 };
                eps.push(episode(
                    scene,
                    "c",
                    start,
                    base + 0.05 + jitter,
                    50.0 - jitter,
                ));
            }
        }
        eps
    }

    #[test]
    fn the_report_names_a_free_space_rule_other_than_the_flood() {
        let mut eps = suite();
        assert_eq!(free_space_markdown(&eps), "");
        eps[0].free_space = crate::scene::FreeSpaceRule::UnderRoof;
        let md = free_space_markdown(&eps);
        assert_eq!(
            md,
            "\nGround-truth free space: s1: flood (8 episodes); s1: under-roof (1 episodes); \
             s2: flood (9 episodes).\n"
        );
    }

    #[test]
    fn paired_differences_find_the_consistent_winner_only() {
        let rep = report(&suite());
        let ab = rep
            .diff("overall", "a", "b", |c| Some(c.coverage_pp))
            .unwrap();
        assert_eq!(ab.n, 6);
        assert!((ab.mean - 5.0).abs() < 1e-9 && ab.a_better(Better::Higher));
        assert_eq!((ab.wins, ab.ties, ab.losses), (6, 0, 0));
        // Seen from B's side.
        let ba = rep
            .diff("overall", "b", "a", |c| Some(c.coverage_pp))
            .unwrap();
        assert!(ba.mean < 0.0 && ba.ci_high < 0.0 && ba.losses == 6);
        // A and C differ by noise around zero.
        let ac = rep
            .diff("overall", "a", "c", |c| Some(c.coverage_pp))
            .unwrap();
        assert!(!ac.significant(), "{ac:?}");
        // AUC of a linear curve to c over 10 steps: c * 5.5 / 10.
        let cell = &rep.cells["s1"]["a"];
        assert!(
            (cell.auc_pct_mean - 100.0 * 0.75 * 0.55).abs() < 1e-3,
            "{}",
            cell.auc_pct_mean
        );
        // Milestones: 50 % is reached by every episode of A on s1 (0.65..0.85 final).
        assert_eq!(cell.milestones[0].reached, 3);
        assert_eq!(cell.milestones[3].reached, 0);
        assert!((cell.seconds_per_step.render - 0.1).abs() < 1e-12);
    }

    #[test]
    fn correct_coverage_is_reported_only_where_episodes_recorded_it() {
        let old = suite();
        assert!(correct_coverage_markdown(&report(&old), &["a".into(), "b".into()]).is_empty());
        // Recorded: A holds 8 points of its coverage wrongly (speckle), B none.
        let eps: Vec<EpisodeResult> = old
            .into_iter()
            .map(|mut e| {
                let wrong = if e.policy == "a" { 0.08 } else { 0.0 };
                e.correct_coverage = Some(e.coverage - wrong);
                e
            })
            .collect();
        let rep = report(&eps);
        let d = rep
            .diff("overall", "a", "b", |c| c.correct_coverage_pp)
            .unwrap();
        // +5 points of coverage, −3 points of correct coverage.
        assert!((d.mean + 3.0).abs() < 1e-9 && d.significant(), "{d:?}");
        assert!((rep.cells["s1"]["b"].correct_coverage_pct_mean - 70.0).abs() < 1e-9);
        let md = correct_coverage_markdown(&rep, &["a".into(), "b".into()]);
        assert!(md.contains("| a − b | 6 | **-3.0 ["), "{md}");
        assert!(md.contains("| s1 | 67.0 | 70.0 |"), "{md}");
    }

    #[test]
    fn bold_only_for_a_significant_best() {
        let rep = report(&suite());
        let pol: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        // A's mean is best but not significantly better than C: no bold coverage anywhere.
        let md = markdown(&rep, &pol, "t");
        let overall = md.lines().find(|l| l.starts_with("| **overall**")).unwrap();
        assert_eq!(
            overall.matches("**").count(),
            2,
            "only the row name is bold: {overall}"
        );
        // Without C, A is significantly best in coverage, Chamfer and AUC.
        let two: Vec<String> = ["a", "b"].map(String::from).to_vec();
        let md = markdown(&rep, &two, "t");
        let overall = md.lines().find(|l| l.starts_with("| **overall**")).unwrap();
        assert!(overall.contains("| **75.0 ± 8.9** |"), "{overall}");
        assert!(overall.contains("| **50.00 ± 0.00** |"), "{overall}");
        let pairs = pairs_markdown(&rep, |c| c.a == "a" && c.b == "b", "p");
        assert!(
            pairs.contains("| **overall** | a − b | 6 | **+5.0"),
            "{pairs}"
        );
        assert!(pairs.contains("(A)"), "{pairs}");
    }
}
