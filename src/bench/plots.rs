//! The bench's figures (`plots/`, embedded in `report.md`): coverage vs step
//! per policy, the mean over starts × runs with a min–max band, per scene
//! (`coverage_scenes.png`) and over the suite with steps normalised by each
//! episode's budget (`coverage_overall.png`).

use std::path::Path;

use crate::episode::EpisodeResult;
use crate::error::Result;
use crate::export::plot::{PALETTE, Panel, Series, write_panels_png};

/// Coverage % of `curve` after step `k` (1-based); an episode that stopped
/// early keeps its last value.
fn at_step(curve: &[f32], k: usize) -> f64 {
    let i = k.clamp(1, curve.len()) - 1;
    100.0 * curve[i] as f64
}

/// Points `(x, y)` of a mean curve.
type Line = Vec<(f64, f64)>;
/// Points `(x, low, high)` of a band around it.
type Band = Vec<(f64, f64, f64)>;

/// Mean and min–max over `curves` sampled at `xs` by `sample`.
fn band(
    episodes: &[&EpisodeResult],
    xs: &[f64],
    sample: impl Fn(&EpisodeResult, f64) -> f64,
) -> (Line, Band) {
    let mut line = Vec::with_capacity(xs.len());
    let mut band = Vec::with_capacity(xs.len());
    for &x in xs {
        let v: Vec<f64> = episodes.iter().map(|e| sample(e, x)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            });
        line.push((x, mean));
        band.push((x, lo, hi));
    }
    (line, band)
}

fn series_of(
    episodes: &[EpisodeResult],
    policies: &[String],
    scene: Option<&str>,
    xs: &[f64],
    sample: impl Fn(&EpisodeResult, f64) -> f64 + Copy,
) -> Vec<Series> {
    policies
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let eps: Vec<&EpisodeResult> = episodes
                .iter()
                .filter(|e| &e.policy == p && scene.is_none_or(|s| e.scene == s))
                .collect();
            if eps.is_empty() {
                return None;
            }
            let (line, band) = band(&eps, xs, sample);
            Some(Series {
                label: format!("{p} (n={})", eps.len()),
                color: PALETTE[i % PALETTE.len()],
                line,
                band,
                markers: false,
            })
        })
        .collect()
}

/// Writes the figures; returns `(title, path relative to out_dir)` of each.
pub fn write_bench_plots(
    out_dir: &Path,
    episodes: &[EpisodeResult],
    policies: &[String],
) -> Result<Vec<(String, String)>> {
    let with_curves: Vec<EpisodeResult> = episodes
        .iter()
        .filter(|e| !e.coverage_curve.is_empty() && policies.contains(&e.policy))
        .cloned()
        .collect();
    if with_curves.is_empty() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    // Over the suite: steps as a fraction of each episode's budget.
    let xs: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
    let overall = Panel {
        title: "suite: coverage vs fraction of the step budget".into(),
        x_label: "step / budget".into(),
        y_label: "coverage %".into(),
        x_range: (0.0, 1.0),
        y_range: (0.0, 100.0),
        y_log: false,
        series: series_of(&with_curves, policies, None, &xs, |e, f| {
            at_step(
                &e.coverage_curve,
                (f * e.step_budget as f64).ceil() as usize,
            )
        }),
    };
    let file = "plots/coverage_overall.png";
    write_panels_png(&out_dir.join(file), &[overall], 1, (760, 480))?;
    out.push(("coverage over the suite".to_string(), file.to_string()));
    // Per scene: absolute steps.
    let mut scenes: Vec<&str> = Vec::new();
    for e in &with_curves {
        if !scenes.contains(&e.scene.as_str()) {
            scenes.push(&e.scene);
        }
    }
    let panels: Vec<Panel> = scenes
        .iter()
        .map(|s| {
            let budget = with_curves
                .iter()
                .filter(|e| e.scene == *s)
                .map(|e| e.step_budget.max(e.coverage_curve.len() as u32))
                .max()
                .unwrap_or(1)
                .max(1);
            let xs: Vec<f64> = (1..=budget).map(f64::from).collect();
            Panel {
                title: s.to_string(),
                x_label: "step".into(),
                y_label: "coverage %".into(),
                x_range: (1.0, budget as f64),
                y_range: (0.0, 100.0),
                y_log: false,
                series: series_of(&with_curves, policies, Some(s), &xs, |e, k| {
                    at_step(&e.coverage_curve, k as usize)
                }),
            }
        })
        .collect();
    let file = "plots/coverage_scenes.png";
    write_panels_png(&out_dir.join(file), &panels, 3, (520, 360))?;
    out.push(("coverage per scene".to_string(), file.to_string()));
    Ok(out)
}
