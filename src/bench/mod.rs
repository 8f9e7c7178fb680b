//! The benchmark harness: suites × policies × start poses × runs, one
//! independent deterministic episode each. Every finished episode is written
//! atomically to `OUT/episodes/<id>.json`, so an interrupted bench resumes
//! where it stopped (finished ids are skipped) with nothing lost or
//! duplicated; `--shard i/N` runs every N-th episode for job arrays, and
//! `merge` combines shard folders. The report is the paper-style table.
//!
//! An episode that fails (an error or a panic: a scene that does not load,
//! a map over the GPU's limits, ...) is written to
//! `OUT/episodes/<id>.failed.json` ([`EpisodeFailure`]) and the bench goes
//! on; `report.md` lists the failures and the command exits non-zero. A
//! rerun retries only the failed episodes (finished ids are skipped).

pub mod compare;
pub mod plots;
pub mod report;
pub mod stats;

pub use report::{COMPUTE_HEADING, Cell, Report, markdown, report, results_part, write_report};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::episode::{EpisodeConfig, EpisodeResult, run_spec};
use crate::error::{Error, Result};
use crate::export::write_atomic;
use crate::gpu::GpuContext;
use crate::policy::PolicyKind;
use crate::policy::registry::{LoadedModel, PolicySpec};
use crate::scene::load::{LoadOptions, UpAxis};
use crate::scene::{FreeSpaceRule, Scene};
use crate::sensor::camera::Pose;

/// One scene of a suite file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SuiteEntry {
    /// A mesh path (relative to the suite file) or `proc:NAME`.
    pub scene: String,
    #[serde(default)]
    pub step_budget: Option<u32>,
    /// Start poses `[x, y, z, yaw_deg]` (world frame after the up-axis conversion).
    #[serde(default)]
    pub starts: Vec<[f32; 4]>,
    #[serde(default)]
    pub up: Option<UpAxis>,
    #[serde(default)]
    pub scale: Option<f32>,
    /// Ground-truth free space rule (`flood` unless given; `under-roof` for
    /// a room cut open at a side).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_space: Option<FreeSpaceRule>,
}

/// A suite: scenes with their budgets and start poses.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Suite {
    pub name: String,
    pub scenes: Vec<SuiteEntry>,
    /// Policy settings for every episode of the suite (any subset of
    /// `scage`, `frontier`, `nbvp` fields; the rest keep their defaults).
    #[serde(default)]
    pub policy_config: crate::policy::registry::PolicyConfigs,
    /// Folder relative paths resolve against.
    #[serde(skip)]
    pub base: PathBuf,
}

impl Suite {
    /// A suite of `scenes` with their own budgets and start poses and the
    /// default policy settings.
    fn of_scenes(name: String, scenes: impl Iterator<Item = String>) -> Suite {
        Suite {
            name,
            scenes: scenes
                .map(|scene| SuiteEntry {
                    scene,
                    step_budget: None,
                    starts: vec![],
                    up: None,
                    scale: None,
                    free_space: None,
                })
                .collect(),
            policy_config: Default::default(),
            base: PathBuf::from("."),
        }
    }

    /// `proc-10` (test), `proc-dev` (development), a suite `.json` file,
    /// or a folder of meshes.
    pub fn load(spec: &str) -> Result<Suite> {
        let named = match spec {
            "proc-10" => Some(&crate::scene::suite::PROC_10),
            "proc-dev" => Some(&crate::scene::suite::PROC_DEV),
            _ => None,
        };
        if let Some(scenes) = named {
            let scenes = scenes.iter().map(|s| format!("proc:{}", s.name));
            return Ok(Suite::of_scenes(spec.into(), scenes));
        }
        let path = Path::new(spec);
        if path.is_dir() {
            let files = crate::scene::load::mesh_files(path)?;
            if files.is_empty() {
                return Err(Error::invalid(
                    "--suite",
                    format!("{spec}: no .glb/.gltf/.ply/.obj files"),
                ));
            }
            let name = path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            let scenes = files.iter().map(|f| f.display().to_string());
            return Ok(Suite::of_scenes(name, scenes));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut suite: Suite = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(spec.to_string(), format!("not a suite file: {e}")))?;
        suite.base = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        Ok(suite)
    }

    /// The scene of an entry, with the entry's budget and start poses applied.
    pub fn scene(&self, e: &SuiteEntry) -> Result<Scene> {
        let name = if e.scene.starts_with("proc:") || Path::new(&e.scene).is_absolute() {
            e.scene.clone()
        } else {
            self.base.join(&e.scene).display().to_string()
        };
        let mut scene = Scene::load(
            &name,
            &LoadOptions {
                up: e.up,
                scale: e.scale.unwrap_or(1.0),
            },
        )?;
        if let Some(b) = e.step_budget {
            if b == 0 {
                return Err(Error::invalid(
                    format!("suite {}: scene {}: step_budget", self.name, e.scene),
                    "0; expected at least 1 step",
                ));
            }
            scene.step_budget = b;
        }
        scene.free_space = e.free_space.unwrap_or_default();
        if !e.starts.is_empty() {
            scene.start_poses = e
                .starts
                .iter()
                .map(|s| Pose::new(glam::Vec3::new(s[0], s[1], s[2]), s[3].to_radians(), 0.0))
                .collect();
        }
        // A mesh without listed starts gets sampled ones (`scage scene starts`).
        scene.ensure_start_poses(crate::scene::SAMPLED_STARTS)?;
        Ok(scene)
    }
}

/// One planned episode.
#[derive(Clone, Debug)]
pub struct EpisodeId {
    pub scene_index: usize,
    pub scene: String,
    pub policy: PolicySpec,
    pub start: usize,
    pub run: usize,
}

impl EpisodeId {
    /// File-name-safe id.
    pub fn key(&self) -> String {
        let s: String = self
            .scene
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let p: String = self
            .policy
            .label()
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        format!("{s}__{p}__s{}__r{}", self.start, self.run)
    }

    /// Episode seed: shared by all policies for the same scene, start and run.
    pub fn seed(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in self.scene.bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
        h ^ ((self.start as u64) << 32) ^ (self.run as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
    }
}

/// An episode that did not finish: what it was and why
/// (`episodes/<id>.failed.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeFailure {
    pub scene: String,
    pub policy: String,
    pub start: usize,
    pub run: usize,
    pub seed: u64,
    /// The error (or panic message), one line.
    pub error: String,
}

/// File name suffix of a failed episode's record.
const FAILED_SUFFIX: &str = ".failed.json";

fn is_failure_file(p: &Path) -> bool {
    p.file_name()
        .is_some_and(|f| f.to_string_lossy().ends_with(FAILED_SUFFIX))
}

/// What one call of [`run_bench`] did.
#[derive(Clone, Debug, Default)]
pub struct BenchProgress {
    /// Episodes run to the end now.
    pub ran: usize,
    /// Episodes skipped as finished before.
    pub skipped: usize,
    /// Episodes that failed now (each also in `episodes/<id>.failed.json`).
    pub failed: Vec<EpisodeFailure>,
}

/// Runs one episode, turning a panic into an error so the bench can go on.
fn run_guarded(
    run: impl FnOnce() -> Result<EpisodeResult>,
) -> std::result::Result<EpisodeResult, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(e.to_string()),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(format!("panic: {msg}"))
        }
    }
}

/// Parses `i/N` (0 ≤ i < N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::invalid("--shard", format!("{s:?}; expected i/N with 0 <= i < N"));
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The shard from Slurm's job-array variables, if set.
pub fn shard_from_env() -> Option<(usize, usize)> {
    let i = std::env::var("SLURM_ARRAY_TASK_ID").ok()?.parse().ok()?;
    let n = std::env::var("SLURM_ARRAY_TASK_COUNT").ok()?.parse().ok()?;
    (n > 0 && i < n).then_some((i, n))
}

/// All episodes of a bench, in a fixed order.
pub fn plan_episodes(
    suite: &Suite,
    policies: &[PolicySpec],
    starts: usize,
    runs: usize,
) -> Vec<EpisodeId> {
    let mut out = Vec::new();
    for (si, e) in suite.scenes.iter().enumerate() {
        for p in policies {
            for start in 0..starts {
                for run in 0..runs {
                    out.push(EpisodeId {
                        scene_index: si,
                        scene: e.scene.clone(),
                        policy: p.clone(),
                        start,
                        run,
                    });
                }
            }
        }
    }
    out
}

/// Runs the bench's episodes of shard `shard` that are not finished yet
/// (failed ones are retried). A failing episode is recorded and skipped;
/// only errors of the bench itself (writing results, bad flags) stop it.
pub fn run_bench(
    ctx: &GpuContext,
    suite: &Suite,
    episodes: &[EpisodeId],
    model: Option<&LoadedModel>,
    template: &EpisodeConfig,
    out_dir: &Path,
    shard: (usize, usize),
) -> Result<BenchProgress> {
    let dir = out_dir.join("episodes");
    let mine: Vec<&EpisodeId> = episodes
        .iter()
        .enumerate()
        .filter(|(i, _)| i % shard.1 == shard.0)
        .map(|(_, e)| e)
        .collect();
    let mut progress = BenchProgress::default();
    let mut scene_cache: Option<(usize, std::result::Result<Scene, String>)> = None;
    let bar = crate::progress::progress(mine.len() as u64, "episodes");
    for id in mine {
        let path = dir.join(format!("{}.json", id.key()));
        let failed_path = dir.join(format!("{}{FAILED_SUFFIX}", id.key()));
        if path.exists() {
            progress.skipped += 1;
            bar.inc(1);
            continue;
        }
        if scene_cache
            .as_ref()
            .is_none_or(|(i, _)| *i != id.scene_index)
        {
            let scene = suite
                .scene(&suite.scenes[id.scene_index])
                .map_err(|e| e.to_string());
            scene_cache = Some((id.scene_index, scene));
        }
        let loaded = &scene_cache.as_ref().expect("loaded").1;
        if let Ok(scene) = loaded
            && id.start >= scene.start_poses.len()
        {
            return Err(Error::invalid(
                "--starts",
                format!(
                    "{} has only {} start poses",
                    scene.name,
                    scene.start_poses.len()
                ),
            ));
        }
        let cfg = EpisodeConfig {
            seed: id.seed(),
            policies: suite.policy_config.clone(),
            ..template.clone()
        };
        let outcome = match loaded {
            Ok(scene) => run_guarded(|| {
                run_spec(ctx, scene, id.start, &id.policy, model, &cfg, None).map(|(r, _)| r)
            }),
            Err(e) => Err(e.clone()),
        };
        match outcome {
            Ok(result) => {
                write_atomic(
                    &path,
                    &serde_json::to_vec_pretty(&result).expect("serialisable"),
                )?;
                if failed_path.exists() {
                    std::fs::remove_file(&failed_path).map_err(|e| Error::io(&failed_path, e))?;
                }
                progress.ran += 1;
            }
            Err(error) => {
                let failure = EpisodeFailure {
                    scene: id.scene.clone(),
                    policy: id.policy.label(),
                    start: id.start,
                    run: id.run,
                    seed: cfg.seed,
                    error: error.replace('\n', " "),
                };
                bar.suspend(|| eprintln!("scage: episode {} failed: {}", id.key(), failure.error));
                write_atomic(
                    &failed_path,
                    &serde_json::to_vec_pretty(&failure).expect("serialisable"),
                )?;
                progress.failed.push(failure);
            }
        }
        // The report always reflects every finished episode, so a long run
        // can be read (and a crash loses nothing) before it ends.
        write_report(out_dir)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(progress)
}

/// Copies finished episodes from shard folders into `out_dir` (ids are unique, so nothing duplicates).
pub fn merge(shard_dirs: &[PathBuf], out_dir: &Path) -> Result<usize> {
    let dst = out_dir.join("episodes");
    std::fs::create_dir_all(&dst).map_err(|e| Error::io(&dst, e))?;
    let mut n = 0;
    for d in shard_dirs {
        let src = d.join("episodes");
        for e in std::fs::read_dir(&src).map_err(|e| Error::io(&src, e))? {
            let p = e.map_err(|e| Error::io(&src, e))?.path();
            if p.extension().is_some_and(|x| x == "json") {
                let to = dst.join(p.file_name().expect("file"));
                let succeeded = is_failure_file(&p)
                    && dst
                        .join(
                            p.file_name()
                                .expect("file")
                                .to_string_lossy()
                                .replace(FAILED_SUFFIX, ".json"),
                        )
                        .exists();
                if !to.exists() && !succeeded {
                    std::fs::copy(&p, &to).map_err(|e| Error::io(&to, e))?;
                    n += 1;
                }
            }
        }
    }
    Ok(n)
}

/// The `.json` files of `out_dir/episodes`, sorted; `failed` picks the
/// failure records, else the finished episodes.
fn episode_files(out_dir: &Path, failed: bool) -> Result<Vec<PathBuf>> {
    let dir = out_dir.join("episodes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| Error::io(&dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json") && is_failure_file(p) == failed)
        .collect();
    files.sort();
    Ok(files)
}

fn read_json_files<T: serde::de::DeserializeOwned>(files: &[PathBuf]) -> Result<Vec<T>> {
    files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            serde_json::from_str(&text)
                .map_err(|e| Error::invalid(p.display().to_string(), e.to_string()))
        })
        .collect()
}

/// What a resumed bench compares in a finished episode.
#[derive(Deserialize)]
pub struct Provenance {
    #[serde(default)]
    code_version: String,
    #[serde(default)]
    policy_config: serde_json::Value,
    #[serde(default)]
    free_space: FreeSpaceRule,
}

/// One finished episode of a bench, as a resumed bench checks it.
pub struct Finished<'e> {
    pub path: PathBuf,
    pub id: &'e EpisodeId,
    pub provenance: Provenance,
}

/// The finished episodes of `episodes` (this shard's share) in `out_dir`
/// and what made them, each file read once for all the resume checks
/// (`episodes_of_other_*`).
pub fn finished_episodes<'e>(
    episodes: &'e [EpisodeId],
    out_dir: &Path,
    shard: (usize, usize),
) -> Result<Vec<Finished<'e>>> {
    let mut out = Vec::new();
    for (i, id) in episodes.iter().enumerate() {
        let path = out_dir.join("episodes").join(format!("{}.json", id.key()));
        if i % shard.1 != shard.0 || !path.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let provenance: Provenance = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
        out.push(Finished {
            path,
            id,
            provenance,
        });
    }
    Ok(out)
}

/// The episodes of `finished` ([`finished_episodes`]) that another version
/// of the code produced, as `(file, its version)`; an episode written
/// before versions were recorded reads as "not recorded". A resumed bench
/// must not silently mix them with new episodes: a change to a policy
/// changes its episodes, and the report would compare old and new.
pub fn episodes_of_other_versions(finished: &[Finished]) -> Vec<(PathBuf, String)> {
    finished
        .iter()
        .filter(|f| f.provenance.code_version != crate::episode::CODE_VERSION)
        .map(|f| {
            let version = match f.provenance.code_version.is_empty() {
                true => "not recorded".to_string(),
                false => f.provenance.code_version.clone(),
            };
            (f.path.clone(), version)
        })
        .collect()
}

/// `value` as an episode file holding it reads back, to compare with what
/// was read from one: serde_json (without its `float_roundtrip` feature)
/// may parse a 17-digit float one ulp away from the value it wrote, and an
/// f32 such as 0.0038457108 prints as 17 digits, so the in-memory value of
/// this very bench would otherwise differ from its own record.
fn as_read_back(value: &serde_json::Value) -> serde_json::Value {
    serde_json::from_str(&value.to_string()).expect("a JSON value reads back")
}

/// The SCAGE episodes of `finished` ([`finished_episodes`]) scored with
/// other Δ-Net weights than `weights`
/// ([`crate::policy::registry::LoadedModel::describe`]), as `(file, their
/// weights' recipe)`: a resumed bench with another `--weights` or
/// `--ensemble-weights` must not report them under one label.
pub fn episodes_of_other_weights(
    finished: &[Finished],
    weights: &serde_json::Value,
) -> Vec<(PathBuf, String)> {
    let weights = as_read_back(weights);
    finished
        .iter()
        .filter(|f| {
            f.id.policy.kind == PolicyKind::Scage
                && f.provenance.policy_config["weights"] != weights
        })
        .map(|f| {
            let recipe = f.provenance.policy_config["weights"]["recipe"]
                .as_str()
                .unwrap_or("not recorded")
                .to_string();
            (f.path.clone(), recipe)
        })
        .collect()
}

/// The episodes of `finished` ([`finished_episodes`]) measured under
/// another ground-truth free-space rule than their suite entry's
/// (`free_space`), as `(file, their rule)`: coverage under two rules is not
/// comparable, so a resumed bench must not mix them.
pub fn episodes_of_other_free_space(
    suite: &Suite,
    finished: &[Finished],
) -> Vec<(PathBuf, FreeSpaceRule)> {
    finished
        .iter()
        .filter(|f| {
            f.provenance.free_space
                != suite.scenes[f.id.scene_index]
                    .free_space
                    .unwrap_or_default()
        })
        .map(|f| (f.path.clone(), f.provenance.free_space))
        .collect()
}

/// The episodes of `finished` ([`finished_episodes`]) whose recorded
/// policy settings differ from those the suite's `policy_config` gives
/// their label now, as `(file, the first field that differs)`. Labels do
/// not name every setting (`smooth_radius_m`, `occupied_only`, ...), so a
/// suite edited between sittings would otherwise mix two policies under one
/// label. SCAGE's `weights` are
/// checked on their own ([`episodes_of_other_weights`]); a field that only
/// one side has (an episode from before the field existed) is no
/// difference.
pub fn episodes_of_other_settings(suite: &Suite, finished: &[Finished]) -> Vec<(PathBuf, String)> {
    finished
        .iter()
        .filter_map(|f| {
            let mut recorded = f.provenance.policy_config.clone();
            if let Some(o) = recorded.as_object_mut() {
                o.remove("weights");
            }
            let expected = as_read_back(&crate::policy::registry::settings_json(
                &f.id.policy,
                &suite.policy_config,
            ));
            first_difference(&recorded, &expected, "").map(|field| (f.path.clone(), field))
        })
        .collect()
}

/// The first field (as `a.b.c`) in which `recorded` and `expected` hold
/// different values, ignoring fields that only one of them has.
fn first_difference(
    recorded: &serde_json::Value,
    expected: &serde_json::Value,
    at: &str,
) -> Option<String> {
    match (recorded, expected) {
        (serde_json::Value::Object(r), serde_json::Value::Object(e)) => {
            r.iter().find_map(|(k, rv)| {
                let path = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                e.get(k).and_then(|ev| first_difference(rv, ev, &path))
            })
        }
        (r, e) if r == e => None,
        _ => Some(at.to_string()),
    }
}

/// Reads every finished episode of `out_dir`.
pub fn read_episodes(out_dir: &Path) -> Result<Vec<EpisodeResult>> {
    read_json_files(&episode_files(out_dir, false)?)
}

/// Reads every failed episode of `out_dir` not retried successfully since.
pub fn read_failures(out_dir: &Path) -> Result<Vec<EpisodeFailure>> {
    read_json_files(&episode_files(out_dir, true)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finished_episodes_of_other_code_versions_are_found() {
        let suite = Suite::of_scenes("t".into(), ["proc:tiny".to_string()].into_iter());
        let policies = vec![PolicySpec::parse("frontier").unwrap()];
        let episodes = plan_episodes(&suite, &policies, 1, 3);
        let out = std::env::temp_dir().join(format!("scage-versions-{}", std::process::id()));
        let dir = out.join("episodes");
        std::fs::create_dir_all(&dir).unwrap();
        let write = |id: &EpisodeId, body: &str| {
            std::fs::write(dir.join(format!("{}.json", id.key())), body).unwrap()
        };
        let this = crate::episode::CODE_VERSION;
        write(&episodes[0], &format!(r#"{{"code_version": "{this}"}}"#));
        write(&episodes[1], r#"{"code_version": "0123abcd"}"#);
        write(
            &episodes[2],
            r#"{"scene": "written before versions were recorded"}"#,
        );
        let other =
            episodes_of_other_versions(&finished_episodes(&episodes, &out, (0, 1)).unwrap());
        let names: Vec<(String, String)> = other
            .iter()
            .map(|(p, v)| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    v.clone(),
                )
            })
            .collect();
        assert_eq!(
            names,
            vec![
                (
                    format!("{}.json", episodes[1].key()),
                    "0123abcd".to_string()
                ),
                (
                    format!("{}.json", episodes[2].key()),
                    "not recorded".to_string()
                ),
            ]
        );
        // Another shard's episodes are not this process's concern.
        let shard_1 =
            episodes_of_other_versions(&finished_episodes(&episodes, &out, (0, 2)).unwrap());
        assert_eq!(shard_1.len(), 1, "{shard_1:?}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_zero_step_budget_in_a_suite_is_an_error_naming_it() {
        let mut suite = Suite::of_scenes("mine".into(), ["proc:tiny".to_string()].into_iter());
        suite.scenes[0].step_budget = Some(0);
        let e = suite.scene(&suite.scenes[0]).unwrap_err().to_string();
        assert!(
            e.contains("suite mine") && e.contains("proc:tiny") && e.contains("step_budget"),
            "{e}"
        );
        suite.scenes[0].step_budget = Some(7);
        assert_eq!(suite.scene(&suite.scenes[0]).unwrap().step_budget, 7);
    }

    #[test]
    fn finished_scage_episodes_of_other_weights_are_found() {
        let suite = Suite::of_scenes("t".into(), ["proc:tiny".to_string()].into_iter());
        let policies = vec![
            PolicySpec::parse("scage").unwrap(),
            PolicySpec::parse("frontier").unwrap(),
        ];
        let episodes = plan_episodes(&suite, &policies, 1, 2);
        let (scage, frontier): (Vec<_>, Vec<_>) = episodes
            .iter()
            .partition(|e| e.policy.kind == PolicyKind::Scage);
        let out = std::env::temp_dir().join(format!("scage-weights-{}", std::process::id()));
        let dir = out.join("episodes");
        std::fs::create_dir_all(&dir).unwrap();
        let write = |id: &EpisodeId, body: serde_json::Value| {
            std::fs::write(dir.join(format!("{}.json", id.key())), body.to_string()).unwrap()
        };
        // The 8000-step default's final loss (before 12000 steps), an f32 whose f64 has 17
        // digits that serde_json reads back one ulp off: the same weights
        // must still be the same after the round trip through the file.
        let loss = 0.003_845_710_8_f32;
        let ours = serde_json::json!({"recipe": "scage train --seed 0", "networks": 1,
            "final_loss": loss});
        let theirs = serde_json::json!({"recipe": "scage train --seed 1", "networks": 1,
            "final_loss": loss});
        write(
            scage[0],
            serde_json::json!({"policy_config": {"weights": ours}}),
        );
        write(
            scage[1],
            serde_json::json!({"policy_config": {"weights": theirs}}),
        );
        // Frontier episodes have no weights and are never "other weights".
        write(frontier[0], serde_json::json!({"policy_config": {}}));
        let other =
            episodes_of_other_weights(&finished_episodes(&episodes, &out, (0, 1)).unwrap(), &ours);
        assert_eq!(
            other,
            vec![(
                dir.join(format!("{}.json", scage[1].key())),
                "scage train --seed 1".to_string()
            )]
        );
        // The same recipe with an ensemble is other weights too.
        let ensemble = serde_json::json!({"recipe": "scage train --seed 0", "networks": 2,
            "final_loss": loss});
        let other = episodes_of_other_weights(
            &finished_episodes(&episodes, &out, (0, 1)).unwrap(),
            &ensemble,
        );
        assert_eq!(other.len(), 2, "{other:?}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn finished_episodes_of_other_policy_settings_are_found() {
        let mut suite = Suite::of_scenes("t".into(), ["proc:tiny".to_string()].into_iter());
        let policies = vec![
            PolicySpec::parse("scage").unwrap(),
            PolicySpec::parse("nbvp").unwrap(),
        ];
        let episodes = plan_episodes(&suite, &policies, 1, 1);
        let out = std::env::temp_dir().join(format!("scage-settings-{}", std::process::id()));
        let dir = out.join("episodes");
        std::fs::create_dir_all(&dir).unwrap();
        let settings = crate::policy::registry::settings_json;
        for id in &episodes {
            let mut recorded = settings(&id.policy, &suite.policy_config);
            recorded["weights"] = serde_json::json!({"recipe": "any"});
            let body = serde_json::json!({ "policy_config": recorded });
            std::fs::write(dir.join(format!("{}.json", id.key())), body.to_string()).unwrap();
        }
        let other = |suite: &Suite| {
            episodes_of_other_settings(suite, &finished_episodes(&episodes, &out, (0, 1)).unwrap())
        };
        assert_eq!(other(&suite), vec![]);
        // The same label with smoothing on: no label part names it.
        suite.policy_config =
            serde_json::from_str(r#"{"scage": {"score": {"smooth_radius_m": 0.1}}}"#).unwrap();
        let scage_file = dir.join(format!("{}.json", episodes[0].key()));
        assert_eq!(
            other(&suite),
            vec![(scage_file.clone(), "score.smooth_radius_m".to_string())]
        );
        suite.policy_config = serde_json::from_str(r#"{"nbvp": {"nodes": 7}}"#).unwrap();
        let nbvp_file = dir.join(format!("{}.json", episodes[1].key()));
        assert_eq!(other(&suite), vec![(nbvp_file, "nodes".to_string())]);
        // An episode written before a field existed differs in no field.
        suite.policy_config = Default::default();
        let mut old = settings(&episodes[0].policy, &suite.policy_config);
        old["score"]
            .as_object_mut()
            .unwrap()
            .remove("smooth_radius_m");
        let body = serde_json::json!({ "policy_config": old });
        std::fs::write(&scage_file, body.to_string()).unwrap();
        assert_eq!(other(&suite), vec![]);
        // An f32 setting whose f64 has 17 digits (serde_json reads it back
        // one ulp off) recorded by this very suite is the same setting.
        suite.policy_config =
            serde_json::from_str(r#"{"scage": {"score": {"smooth_radius_m": 0.0038457108}}}"#)
                .unwrap();
        let recorded = settings(&episodes[0].policy, &suite.policy_config);
        let body = serde_json::json!({ "policy_config": recorded });
        std::fs::write(&scage_file, body.to_string()).unwrap();
        assert_eq!(other(&suite), vec![]);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn finished_episodes_of_another_free_space_rule_are_found() {
        let suite_text = r#"{"name": "t", "scenes": [
            {"scene": "proc:tiny"},
            {"scene": "proc:default", "free_space": "under-roof"}]}"#;
        let mut suite: Suite = serde_json::from_str(suite_text).unwrap();
        assert_eq!(suite.scenes[1].free_space, Some(FreeSpaceRule::UnderRoof));
        let episodes = plan_episodes(&suite, &[PolicySpec::parse("frontier").unwrap()], 1, 2);
        let (tiny, default): (Vec<_>, Vec<_>) = episodes.iter().partition(|e| e.scene_index == 0);
        let out = std::env::temp_dir().join(format!("scage-free-space-{}", std::process::id()));
        let dir = out.join("episodes");
        std::fs::create_dir_all(&dir).unwrap();
        let write = |id: &EpisodeId, body: &str| {
            std::fs::write(dir.join(format!("{}.json", id.key())), body).unwrap()
        };
        // An episode without the field was measured under the default flood.
        write(tiny[0], "{}");
        write(tiny[1], r#"{"free_space": "under-roof"}"#);
        write(default[0], r#"{"free_space": "under-roof"}"#);
        write(default[1], "{}");
        let other = episodes_of_other_free_space(
            &suite,
            &finished_episodes(&episodes, &out, (0, 1)).unwrap(),
        );
        let key = |id: &EpisodeId| dir.join(format!("{}.json", id.key()));
        assert_eq!(
            other,
            vec![
                (key(tiny[1]), FreeSpaceRule::UnderRoof),
                (key(default[1]), FreeSpaceRule::Flood),
            ]
        );
        suite.scenes[1].free_space = None;
        let other = episodes_of_other_free_space(
            &suite,
            &finished_episodes(&episodes, &out, (0, 1)).unwrap(),
        );
        assert_eq!(other.len(), 2, "{other:?}");
        assert!(other.iter().all(|(_, r)| *r == FreeSpaceRule::UnderRoof));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_suite_entry_names_its_free_space_rule_or_gets_one_clear_line() {
        let dir = std::env::temp_dir().join(format!("scage-suite-rule-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("suite.json");
        std::fs::write(
            &path,
            r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "free_space": "under-roof"}]}"#,
        )
        .unwrap();
        let suite = Suite::load(path.to_str().unwrap()).unwrap();
        let scene = suite.scene(&suite.scenes[0]).unwrap();
        assert_eq!(scene.free_space, FreeSpaceRule::UnderRoof);
        std::fs::write(
            &path,
            r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "free_space": "roof"}]}"#,
        )
        .unwrap();
        let e = Suite::load(path.to_str().unwrap()).unwrap_err().to_string();
        assert!(
            e.contains("suite.json") && e.contains("unknown variant") && e.contains("under-roof"),
            "{e}"
        );
        assert!(!e.contains('\n'), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
