//! `scage scene info|export`.

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::export;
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
        Some("ply") => export::ply::write_mesh_ply(out, &scene.mesh),
        Some("glb") => export::glb::write_mesh_glb(out, &scene.mesh),
        _ => Err(Error::invalid(
            "--out",
            format!("{}: expected a .ply or .glb file name", out.display()),
        )),
    }
}
