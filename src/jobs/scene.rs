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
