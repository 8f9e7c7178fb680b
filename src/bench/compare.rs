//! Paired comparison of two bench folders (`scage bench compare A B`): the
//! same policy run by two versions of scage or with two priors, or any
//! label of one folder against any label of the other (`--pair
//! 'scage+split+blind*=nbvp'`). Episodes pair when they share scene, start
//! and seed; the seed encodes the run and does not depend on the policy or
//! the binary, so the pairs are the same episodes a single report pairs.
//!
//! The statistics are the report's ([`super::report`]): the paired
//! bootstrap of the mean difference on coverage, correct coverage, Chamfer
//! and coverage-curve area, per scene and overall.

use std::path::Path;

use super::read_episodes;
use super::report::{Comparison, compare, diff_cell, first_seen, of_scene, row_name};
use super::stats::Better;
use crate::episode::EpisodeResult;
use crate::error::{Error, Result};

/// Parses `--pair A_LABEL=B_LABEL` values; with none, every label found in
/// both folders pairs with itself.
pub fn parse_pairs(specs: &[String]) -> Result<Vec<(String, String)>> {
    specs
        .iter()
        .map(|s| match s.split_once('=') {
            Some((a, b)) if !a.trim().is_empty() && !b.trim().is_empty() => {
                Ok((a.trim().to_string(), b.trim().to_string()))
            }
            _ => Err(Error::invalid(
                "--pair",
                format!("{s:?}; expected A_LABEL=B_LABEL, e.g. scage=scage or scage*=scage"),
            )),
        })
        .collect()
}

/// How a label of folder A or B is shown: `A:scage`, `B:nbvp`.
fn tagged(side: &str, label: &str) -> String {
    format!("{side}:{label}")
}

/// Copies of `eps`, each changed by `edit`.
fn edited(eps: &[EpisodeResult], edit: impl Fn(&mut EpisodeResult)) -> Vec<EpisodeResult> {
    eps.iter()
        .map(|e| {
            let mut e = e.clone();
            edit(&mut e);
            e
        })
        .collect()
}

/// Compares the episodes `a_eps` (folder A) with `b_eps` (folder B) for
/// each `(label in A, label in B)` pair, per scene (in A's order) and
/// overall. `a_name`/`b_name` name the folders in errors. Every pair must
/// have at least one episode in common.
pub fn compare_episodes(
    a_eps: &[EpisodeResult],
    b_eps: &[EpisodeResult],
    pairs: &[(String, String)],
    a_name: &str,
    b_name: &str,
) -> Result<Vec<Comparison>> {
    let labels = |eps| first_seen(eps, |e| &e.policy);
    let (la, lb) = (labels(a_eps), labels(b_eps));
    let pairs: Vec<(String, String)> = if pairs.is_empty() {
        let common: Vec<(String, String)> = la
            .iter()
            .filter(|l| lb.contains(l))
            .map(|l| (l.clone(), l.clone()))
            .collect();
        if common.is_empty() {
            return Err(Error::invalid(
                "--pair",
                format!(
                    "{a_name} ({}) and {b_name} ({}) share no policy label; name the pairs with \
                     --pair A_LABEL=B_LABEL",
                    la.join(", "),
                    lb.join(", ")
                ),
            ));
        }
        common
    } else {
        pairs.to_vec()
    };
    for (a, b) in &pairs {
        for (label, have, folder) in [(a, &la, a_name), (b, &lb, b_name)] {
            if !have.contains(label) {
                return Err(Error::invalid(
                    "--pair",
                    format!(
                        "{folder} has no episode of {label:?}; it has {}",
                        have.join(", ")
                    ),
                ));
            }
        }
    }
    // One list with the labels tagged by their side, so `compare` pairs
    // A's `scage` with B's `scage` and never with A's own.
    let tag =
        |side: &str, eps: &[EpisodeResult]| edited(eps, |e| e.policy = tagged(side, &e.policy));
    let all: Vec<EpisodeResult> = tag("A", a_eps).into_iter().chain(tag("B", b_eps)).collect();
    let scenes = first_seen(a_eps, |e| &e.scene);
    let mut out = Vec::new();
    for (pi, (a, b)) in pairs.iter().enumerate() {
        let (ta, tb) = (tagged("A", a), tagged("B", b));
        let before = out.len();
        for (si, s) in std::iter::once("overall")
            .chain(scenes.iter().map(String::as_str))
            .enumerate()
        {
            // A fixed seed per comparison: the output is reproducible.
            let seed = ((si as u64) << 32) ^ ((pi as u64) << 16) ^ 0xC0;
            out.extend(compare(&of_scene(&all, s), s, &ta, &tb, seed));
        }
        if out.len() == before {
            return Err(Error::invalid(
                "--pair",
                format!(
                    "no episode of {a:?} in {a_name} has the scene, start and seed of one of \
                     {b:?} in {b_name}"
                ),
            ));
        }
    }
    Ok(out)
}

/// Reads both folders' episodes and compares them ([`compare_episodes`]).
pub fn compare_folders(a: &Path, b: &Path, pairs: &[(String, String)]) -> Result<Vec<Comparison>> {
    let read = |dir: &Path| -> Result<Vec<EpisodeResult>> {
        let eps = read_episodes(dir)?;
        if eps.is_empty() {
            return Err(Error::invalid(
                dir.display().to_string(),
                "no finished episode in its episodes/ folder; expected a bench --out folder",
            ));
        }
        Ok(eps)
    };
    let (ea, eb) = (read(a)?, read(b)?);
    compare_episodes(
        &ea,
        &eb,
        pairs,
        &a.display().to_string(),
        &b.display().to_string(),
    )
}

/// The comparison as a markdown table (one row per pair and scene, the
/// overall row first), headed by which folder is A and which is B.
pub fn compare_markdown(comparisons: &[Comparison], a: &Path, b: &Path) -> String {
    let mut s = format!(
        "### Paired differences between two bench folders (A − B)\n\nA: `{}`  \nB: `{}`\n\n\
         | scene | A − B | n | Δ coverage pp [95 % CI] | W/T/L | Δ correct coverage pp | W/T/L | \
         Δ Chamfer ×10⁻³ | W/T/L | Δ AUC pp | W/T/L |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        a.display(),
        b.display()
    );
    for c in comparisons {
        let (cov, cov_w) = diff_cell(Some(c.coverage_pp), Better::Higher, 1);
        let (cor, cor_w) = diff_cell(c.correct_coverage_pp, Better::Higher, 1);
        let (ch, ch_w) = diff_cell(c.chamfer_e3, Better::Lower, 2);
        let (auc, auc_w) = diff_cell(c.auc_pp, Better::Higher, 1);
        s.push_str(&format!(
            "| {} | {} − {} | {} | {cov} | {cov_w} | {cor} | {cor_w} | {ch} | {ch_w} | {auc} | {auc_w} |\n",
            row_name(&c.scene),
            c.a,
            c.b,
            c.coverage_pp.n
        ));
    }
    s.push_str(
        "\nPaired over the episodes both folders ran (same scene, start, seed); interval: 95 % \
         percentile bootstrap of the mean difference (10 000 resamples), as in report.md; \
         **bold** with the better side when the interval excludes 0 and n ≥ 6. W/T/L: episodes \
         where A is better / within 0.1 (pp or ×10⁻³) / worse.\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An episode of `policy` on `scene` from `start`, run `run`, reaching
    /// `coverage` (and `correct` correct coverage).
    fn episode(scene: &str, policy: &str, start: usize, run: u64, coverage: f64) -> EpisodeResult {
        let v = serde_json::json!({
            "scene": scene, "policy": policy, "start": start, "seed": 1000 * run + start as u64,
            "steps": 10, "step_budget": 10, "iterations": 3, "coverage": coverage,
            "correct_coverage": coverage - 0.02,
            "surface": {"accuracy_m2": 0.0, "completeness_m2": 0.0, "chamfer_m2": 0.05,
                        "chamfer_e3": 50.0, "recall_5cm": 0.5, "precision_5cm": 0.5,
                        "reconstruction_points": 10, "gt_points": 10},
            "path_length_m": 4.0, "stop_reason": "step budget", "seconds": 2.0, "steps_per_s": 5.0,
            "timing": {"render": 1.0, "integrate": 0.5, "anomaly": 0.0, "views": 0.0, "gain": 0.0,
                       "planning": 0.2, "metrics": 0.3},
            "coverage_curve": vec![coverage as f32; 10],
        });
        serde_json::from_value(v).unwrap()
    }

    /// Folder A: `scage` 4 points above folder B's `scage` on every
    /// episode, and `nbvp` equal to B's; B also has a run A lacks.
    fn folders() -> (Vec<EpisodeResult>, Vec<EpisodeResult>) {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for scene in ["s1", "s2"] {
            for start in 0..3 {
                for run in 0..2 {
                    let base = 0.6 + 0.05 * start as f64 + 0.01 * run as f64;
                    a.push(episode(scene, "scage", start, run, base + 0.04));
                    a.push(episode(scene, "nbvp", start, run, base));
                    b.push(episode(scene, "scage", start, run, base));
                    b.push(episode(scene, "nbvp", start, run, base));
                }
                b.push(episode(scene, "scage", start, 7, 0.1));
            }
        }
        (a, b)
    }

    #[test]
    fn labels_in_both_folders_pair_with_themselves_on_the_common_episodes() {
        let (a, b) = folders();
        let cmp = compare_episodes(&a, &b, &[], "A", "B").unwrap();
        // Two labels × (overall + two scenes).
        assert_eq!(cmp.len(), 6);
        let scage = cmp
            .iter()
            .find(|c| c.scene == "overall" && c.a == "A:scage" && c.b == "B:scage")
            .unwrap();
        // B's run 7 has no partner in A and is left out.
        assert_eq!(scage.coverage_pp.n, 12);
        assert!((scage.coverage_pp.mean - 4.0).abs() < 1e-9);
        assert!(scage.coverage_pp.significant());
        let correct = scage.correct_coverage_pp.unwrap();
        assert!((correct.mean - 4.0).abs() < 1e-9, "{correct:?}");
        let nbvp = cmp
            .iter()
            .find(|c| c.scene == "s2" && c.a == "A:nbvp")
            .unwrap();
        assert_eq!(nbvp.coverage_pp.n, 6);
        assert_eq!(nbvp.coverage_pp.ties, 6);
        let md = compare_markdown(&cmp, Path::new("a"), Path::new("b"));
        assert!(
            md.contains("| **overall** | A:scage − B:scage | 12 | **+4.0 ["),
            "{md}"
        );
    }

    #[test]
    fn named_pairs_cross_labels_and_bad_names_are_one_clear_error() {
        let (a, b) = folders();
        let pairs = parse_pairs(&["scage=nbvp".to_string()]).unwrap();
        let cmp = compare_episodes(&a, &b, &pairs, "A", "B").unwrap();
        assert_eq!(cmp.len(), 3);
        assert!((cmp[0].coverage_pp.mean - 4.0).abs() < 1e-9);

        let err = parse_pairs(&["scage".to_string()]).unwrap_err().to_string();
        assert!(
            err.contains("--pair") && err.contains("A_LABEL=B_LABEL"),
            "{err}"
        );
        let pairs = parse_pairs(&["scage*=nbvp".to_string()]).unwrap();
        let err = compare_episodes(&a, &b, &pairs, "dirA", "dirB")
            .unwrap_err()
            .to_string();
        assert!(err.contains("dirA has no episode of \"scage*\""), "{err}");
        let only_frontier = edited(&b, |e| e.policy = "frontier".into());
        let err = compare_episodes(&a, &only_frontier, &[], "dirA", "dirB")
            .unwrap_err()
            .to_string();
        assert!(err.contains("share no policy label"), "{err}");
    }

    #[test]
    fn pairs_without_a_common_episode_are_an_error_not_an_empty_table() {
        let (a, _) = folders();
        let other_scene = edited(&a, |e| e.scene = "elsewhere".into());
        let err = compare_episodes(&a, &other_scene, &[], "dirA", "dirB")
            .unwrap_err()
            .to_string();
        assert!(err.contains("has the scene, start and seed"), "{err}");
    }
}
