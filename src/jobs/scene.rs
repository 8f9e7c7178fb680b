//! `scage scene info|export`.

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::sensor::camera::Pose;

/// Summary of a scene, as printed by `scage scene info`.
#[derive(Debug, Serialize)]
pub struct SceneInfo {
    pub name: String,
    pub vertices: usize,
    pub triangles: usize,
    pub degenerate_removed: usize,
    pub bounds_min_m: [f32; 3],
    pub bounds_max_m: [f32; 3],
    pub explore_bounds_min_m: [f32; 3],
    pub explore_bounds_max_m: [f32; 3],
    pub surface_area_m2: f64,
    pub step_budget: u32,
    pub start_poses: Vec<Pose>,
    pub rooms: Option<Vec<crate::scene::procedural::Room>>,
}

pub fn scene_info(scene: &Scene) -> SceneInfo {
    SceneInfo {
        name: scene.name.clone(),
        vertices: scene.stats.vertices,
        triangles: scene.stats.triangles,
        degenerate_removed: scene.stats.degenerate_removed,
        bounds_min_m: scene.stats.bounds.min.to_array(),
        bounds_max_m: scene.stats.bounds.max.to_array(),
        explore_bounds_min_m: scene.explore_bounds.min.to_array(),
        explore_bounds_max_m: scene.explore_bounds.max.to_array(),
        surface_area_m2: scene.stats.surface_area_m2,
        step_budget: scene.step_budget,
        start_poses: scene.start_poses.clone(),
        rooms: scene.procedural.as_ref().map(|a| a.rooms.clone()),
    }
}

/// Writes the scene mesh as `.ply` or `.glb` (chosen by the extension).
pub fn scene_export(scene: &Scene, out: &Path) -> Result<()> {
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("ply") => crate::scene::write_ply::write_mesh_ply(out, &scene.mesh),
        Some("glb") => crate::scene::write_glb::write_mesh_glb(out, &scene.mesh),
        _ => Err(Error::invalid(
            "--out",
            format!("{}: expected a .ply or .glb file name", out.display()),
        )),
    }
}

/// A start pose as `scage scene starts` prints it.
#[derive(Debug, Serialize)]
pub struct StartPose {
    pub position_m: [f32; 3],
    pub yaw_deg: f32,
    /// The same, as `--start-pose` takes it.
    pub start_pose_arg: String,
}

/// `n` valid start poses of `scene` ([`crate::scene::starts::sample_starts`]).
pub fn scene_starts(
    scene: &Scene,
    n: usize,
    seed: u64,
    cfg: &crate::scene::starts::StartConfig,
) -> Result<Vec<StartPose>> {
    let bvh = crate::scene::bvh::FlatBvh::build(&scene.mesh)?;
    let poses = crate::scene::starts::sample_starts(scene, &bvh, n, seed, cfg)?;
    Ok(poses
        .iter()
        .map(|p| {
            let yaw = p.yaw_rad.to_degrees();
            let [x, y, z] = p.position.to_array();
            StartPose {
                position_m: [x, y, z],
                yaw_deg: yaw,
                start_pose_arg: format!("{x:.3},{y:.3},{z:.3},{yaw:.1}"),
            }
        })
        .collect())
}

/// Writes a one-scene suite file with `starts` for `scene` (a mesh path,
/// stored absolute so the suite file can live anywhere, or `proc:NAME`).
pub fn write_starts_suite(
    out: &Path,
    scene: &str,
    up: Option<crate::scene::load::UpAxis>,
    scale: f32,
    free_space: crate::scene::FreeSpaceRule,
    starts: &[StartPose],
) -> Result<()> {
    let scene_ref = if scene.starts_with("proc:") {
        scene.to_string()
    } else {
        std::fs::canonicalize(scene)
            .map_err(|e| Error::io(scene, e))?
            .display()
            .to_string()
    };
    let name = Path::new(scene)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| scene.to_string());
    let suite = crate::bench::Suite {
        name,
        scenes: vec![crate::bench::SuiteEntry {
            scene: scene_ref,
            step_budget: None,
            starts: starts
                .iter()
                .map(|s| [s.position_m[0], s.position_m[1], s.position_m[2], s.yaw_deg])
                .collect(),
            up,
            scale: (scale != 1.0).then_some(scale),
            free_space: (!free_space.is_flood()).then_some(free_space),
        }],
        policy_config: Default::default(),
        base: Default::default(),
    };
    crate::export::write_atomic(
        out,
        &serde_json::to_vec_pretty(&suite).expect("serialisable"),
    )
}

/// One line per named procedural scene, as `scage scene list` prints them.
pub fn scene_list() -> Vec<String> {
    crate::scene::suite::all_named()
        .iter()
        .map(|s| {
            format!(
                "proc:{:<10} {:>5.1} x {:>4.1} m, {} rooms, budget {:>3} steps — {}",
                s.name,
                s.spec.size_m[0],
                s.spec.size_m[1],
                s.spec.rooms,
                s.step_budget,
                s.description
            )
        })
        .collect()
}

/// `scage scene generate`: a random apartment of `seed` (rooms and size
/// `WxL` in metres overriding the drawn ones), written to `out`.
pub fn scene_generate(
    seed: u64,
    rooms: Option<usize>,
    size: Option<&str>,
    out: &Path,
) -> Result<SceneInfo> {
    let mut spec = crate::scene::procedural::ApartmentSpec::random(seed);
    if let Some(r) = rooms {
        spec.rooms = r;
    }
    if let Some(s) = size {
        spec.size_m = parse_size(s)?;
    }
    let scene = Scene::from_spec(
        &format!("proc:seed={seed}"),
        &spec,
        crate::scene::DEFAULT_STEP_BUDGET,
    )?;
    scene_export(&scene, out)?;
    Ok(scene_info(&scene))
}

/// Parses `WxL` (metres), e.g. `9x7`.
pub fn parse_size(s: &str) -> Result<[f32; 2]> {
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    let bad = || Error::invalid("--size", format!("{s:?}; expected WxL in metres, e.g. 9x7"));
    if parts.len() != 2 {
        return Err(bad());
    }
    Ok([
        parts[0].trim().parse().map_err(|_| bad())?,
        parts[1].trim().parse().map_err(|_| bad())?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::FreeSpaceRule;

    #[test]
    fn a_starts_suite_keeps_the_free_space_rule_it_was_given() {
        let dir = std::env::temp_dir().join(format!("scage-starts-suite-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("suite.json");
        let start = StartPose {
            position_m: [1.0, 2.0, 1.2],
            yaw_deg: 90.0,
            start_pose_arg: "1,2,1.2,90".into(),
        };
        for rule in [FreeSpaceRule::Flood, FreeSpaceRule::UnderRoof] {
            write_starts_suite(
                &out,
                "proc:tiny",
                None,
                1.0,
                rule,
                std::slice::from_ref(&start),
            )
            .unwrap();
            let text = std::fs::read_to_string(&out).unwrap();
            assert_eq!(text.contains("free_space"), !rule.is_flood(), "{text}");
            let suite = crate::bench::Suite::load(out.to_str().unwrap()).unwrap();
            let entry = &suite.scenes[0];
            assert_eq!(entry.free_space.unwrap_or_default(), rule);
            assert_eq!(entry.starts, vec![[1.0, 2.0, 1.2, 90.0]]);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
