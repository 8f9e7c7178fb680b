//! `scage bench`: what a bench request means (policy labels, ablations,
//! shards) and running it; the suite, episode and report logic is `bench`.

use std::path::{Path, PathBuf};

use crate::bench::{self, Report, Suite};
use crate::episode::EpisodeConfig;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::policy::PolicyKind;
use crate::policy::registry::{LoadedModel, PolicySpec, effective_label};

/// The utility ablations `--ablations` adds (paper, Table III).
pub const ABLATION_LABELS: [&str; 4] = ["scage[s]", "scage[s/d]", "scage[g/d]", "scage+lookahead"];

/// A bench run as the command line states it.
#[derive(Clone, Debug)]
pub struct BenchRequest {
    /// `proc-10`, a suite `.json` or a folder of meshes.
    pub suite: String,
    /// Comma-separated policy labels.
    pub policies: String,
    pub ablations: bool,
    pub starts: usize,
    pub runs: usize,
    pub steps: Option<u32>,
    /// `i/N`; `None`: from Slurm's array variables, else the whole bench.
    pub shard: Option<String>,
    pub out: PathBuf,
    /// Resume even where finished episodes came from another code version.
    pub mixed_versions: bool,
}

impl BenchRequest {
    /// The policies to run: the labels given, then the ablations not named yet.
    pub fn policy_specs(&self) -> Result<Vec<PolicySpec>> {
        let mut labels: Vec<String> = self
            .policies
            .split(',')
            .map(|p| p.trim().to_string())
            .filter(|p| !p.is_empty())
            .collect();
        if self.ablations {
            for l in ABLATION_LABELS {
                if !labels.iter().any(|x| x == l) {
                    labels.push(l.to_string());
                }
            }
        }
        let specs = labels
            .iter()
            .map(|l| PolicySpec::parse(l))
            .collect::<Result<Vec<_>>>()?;
        if specs.is_empty() {
            return Err(Error::invalid(
                "--policies",
                "empty; expected e.g. scage,frontier,nbvp",
            ));
        }
        Ok(specs)
    }

    /// This process's shard `(i, N)`.
    pub fn shard(&self) -> Result<(usize, usize)> {
        match &self.shard {
            Some(s) => bench::parse_shard(s),
            None => Ok(bench::shard_from_env().unwrap_or((0, 1))),
        }
    }
}

/// Refuses a policy whose label does not name what the suite's
/// `policy_config` makes it run (`scage` with `"combine": "weighted"` runs
/// `scage+blend`): episodes are stored, resumed and paired by label, so a
/// label must say which variant ran.
fn check_labels_name_what_runs(policies: &[PolicySpec], suite: &Suite) -> Result<()> {
    for p in policies {
        let runs = effective_label(p, &suite.policy_config);
        if runs != p.label() {
            return Err(Error::invalid(
                format!("--policies {}", p.label()),
                format!(
                    "the suite {}'s policy_config makes it run as {runs}; expected the label of \
                     what runs (name it {runs}), since the bench pairs episodes by label",
                    suite.name
                ),
            ));
        }
    }
    Ok(())
}

/// What one bench process did.
#[derive(Clone, Debug)]
pub struct BenchOutcome {
    pub suite: String,
    pub shard: (usize, usize),
    pub ran: usize,
    pub already_done: usize,
    /// Episodes that failed in this process (recorded in `episodes/`).
    pub failed: Vec<bench::EpisodeFailure>,
}

/// Runs the request's episodes of this shard (skipping finished ones);
/// `load_model` is called only when a SCAGE policy is among them.
pub fn run(
    ctx: &GpuContext,
    req: &BenchRequest,
    load_model: impl FnOnce() -> Result<LoadedModel>,
) -> Result<BenchOutcome> {
    let suite = Suite::load(&req.suite)?;
    let policies = req.policy_specs()?;
    check_labels_name_what_runs(&policies, &suite)?;
    if req.starts == 0 || req.runs == 0 {
        return Err(Error::invalid("--starts/--runs", "expected at least 1"));
    }
    if req.steps == Some(0) {
        return Err(Error::invalid("--steps", "0; expected at least 1 frame"));
    }
    let shard = req.shard()?;
    let model = if policies.iter().any(|p| p.kind == PolicyKind::Scage) {
        Some(load_model()?)
    } else {
        None
    };
    let episodes = bench::plan_episodes(&suite, &policies, req.starts, req.runs);
    let finished = bench::finished_episodes(&episodes, &req.out, shard)?;
    let other = bench::episodes_of_other_versions(&finished);
    if let Some((first, version)) = other.first()
        && !req.mixed_versions
    {
        return Err(Error::invalid(
            first.display().to_string(),
            format!(
                "was written by {}, this is scage {} ({} finished episode(s) of this bench are \
                 from other versions); a resumed bench would mix them: use a new --out, delete \
                 those episodes, or pass --mixed-versions if the change cannot affect them",
                if version == "not recorded" {
                    "a scage build that did not record its version".to_string()
                } else {
                    format!("scage {version}")
                },
                crate::episode::CODE_VERSION,
                other.len()
            ),
        ));
    }
    let other = bench::episodes_of_other_settings(&suite, &finished);
    if let Some((first, field)) = other.first() {
        return Err(Error::invalid(
            first.display().to_string(),
            format!(
                "was run with another policy setting `{field}` than the suite's policy_config \
                 gives its label now ({} finished episode(s) of this bench differ); a resumed \
                 bench would mix two policies under one label: use a new --out or delete those \
                 episodes",
                other.len()
            ),
        ));
    }
    let other = bench::episodes_of_other_free_space(&suite, &finished);
    if let Some((first, rule)) = other.first() {
        return Err(Error::invalid(
            first.display().to_string(),
            format!(
                "was measured under the {} free-space rule, not its suite entry's ({} finished \
                 episode(s) of this bench differ); a resumed bench would mix coverages of two \
                 ground truths: use a new --out or delete those episodes",
                rule.name(),
                other.len()
            ),
        ));
    }
    if let Some(model) = &model {
        let other = bench::episodes_of_other_weights(&finished, &model.describe());
        if let Some((first, recipe)) = other.first() {
            return Err(Error::invalid(
                first.display().to_string(),
                format!(
                    "was scored with other Δ-Net weights (recipe: {recipe}) than this bench's \
                     ({} finished SCAGE episode(s) of this bench differ); a resumed bench would \
                     mix them under one label: use a new --out or delete those episodes",
                    other.len()
                ),
            ));
        }
    }
    let template = EpisodeConfig {
        step_budget: req.steps,
        ..Default::default()
    };
    let progress = bench::run_bench(
        ctx,
        &suite,
        &episodes,
        model.as_ref(),
        &template,
        &req.out,
        shard,
    )?;
    Ok(BenchOutcome {
        suite: suite.name,
        shard,
        ran: progress.ran,
        already_done: progress.skipped,
        failed: progress.failed,
    })
}

/// Rewrites `report.md/csv/json` in `out` from its episodes.
pub fn report(out: &Path) -> Result<Report> {
    bench::write_report(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_label_that_does_not_name_what_the_suite_runs_is_refused() {
        let mut suite: Suite = serde_json::from_str(
            r#"{"name": "blended", "scenes": [],
                "policy_config": {"scage": {"score": {"combine": "weighted"}}}}"#,
        )
        .unwrap();
        let specs = |l: &str| {
            l.split(',')
                .map(|p| PolicySpec::parse(p).unwrap())
                .collect::<Vec<_>>()
        };
        let err = check_labels_name_what_runs(&specs("nbvp,scage*"), &suite)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("--policies scage*") && err.contains("scage+blend*"),
            "{err}"
        );
        assert!(check_labels_name_what_runs(&specs("nbvp,scage+blend*"), &suite).is_ok());
        suite.policy_config = Default::default();
        assert!(check_labels_name_what_runs(&specs("scage,scage+blend"), &suite).is_ok());
    }
}
