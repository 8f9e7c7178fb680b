//! Map outputs: occupied voxel centres and P̃ as PLY, OctoMap's `.bt` binary
//! format (opens in octovis and OctoMap tools), and a top-down PNG.

use std::path::Path;

use glam::{IVec3, Vec3};

use super::view::MapView;
use super::voxel::VoxelState;
use crate::error::{Error, Result};
use crate::export::{ply::write_points_ply, write_atomic};
use crate::geom::{Aabb, floor_ivec3};

/// Writes the centres of occupied voxels as a PLY point cloud.
pub fn write_occupied_ply(path: &Path, map: &dyn MapView) -> Result<()> {
    let pts: Vec<Vec3> = map
        .observed_voxels()
        .into_iter()
        .filter(|(_, s)| *s == VoxelState::Occupied)
        .map(|(v, _)| map.voxel_center(v))
        .collect();
    write_points_ply(path, &pts, None)
}

/// Writes P̃ (one mean point per voxel), optionally coloured per point.
pub fn write_point_store_ply(
    path: &Path,
    map: &dyn MapView,
    colors: Option<&[[u8; 3]]>,
) -> Result<()> {
    let pts: Vec<Vec3> = map.surface_points().iter().map(|p| p.position).collect();
    write_points_ply(path, &pts, colors)
}

/// OctoMap's tree depth and key offset (`tree_max_val`).
const TREE_DEPTH: u32 = 16;
const KEY_OFFSET: i32 = 1 << 15;

#[derive(Default)]
struct OcNode {
    children: [Option<Box<OcNode>>; 8],
    /// For leaves: occupied (true) or free.
    occupied: bool,
}

impl OcNode {
    fn has_children(&self) -> bool {
        self.children.iter().any(|c| c.is_some())
    }
    fn count(&self) -> usize {
        1 + self
            .children
            .iter()
            .flatten()
            .map(|c| c.count())
            .sum::<usize>()
    }
}

/// Builds the octree OctoMap would hold (no pruning) and serialises it in
/// the `.bt` format: a text header, then per inner node two bytes of 2-bit
/// child codes (children 0–3, 4–7; 01 occupied leaf, 10 free leaf, 11 inner,
/// 00 absent) followed by its inner children, depth first.
pub fn octomap_bt_bytes(map: &dyn MapView) -> Result<Vec<u8>> {
    let mut root = OcNode::default();
    for (v, state) in map.observed_voxels() {
        let key = v + IVec3::splat(KEY_OFFSET);
        if key.cmplt(IVec3::ZERO).any() || key.cmpge(IVec3::splat(1 << 16)).any() {
            return Err(Error::invalid(
                "octomap export",
                format!("voxel {v} is outside OctoMap's ±32768-voxel key range"),
            ));
        }
        let mut node = &mut root;
        for depth in 0..TREE_DEPTH {
            let bit = TREE_DEPTH - 1 - depth;
            let idx =
                ((key.x >> bit) & 1) | (((key.y >> bit) & 1) << 1) | (((key.z >> bit) & 1) << 2);
            node = node.children[idx as usize].get_or_insert_with(Default::default);
        }
        node.occupied = state == VoxelState::Occupied;
    }
    let size = if root.has_children() { root.count() } else { 0 };
    let mut out = format!(
        "# Octomap OcTree binary file\n# (written by scage)\nid OcTree\nsize {size}\nres {}\ndata\n",
        map.voxel_size()
    )
    .into_bytes();
    if size > 0 {
        write_bt_node(&root, &mut out);
    }
    Ok(out)
}

fn write_bt_node(node: &OcNode, out: &mut Vec<u8>) {
    let mut bits = [0u8; 2];
    for (i, child) in node.children.iter().enumerate() {
        let code: u8 = match child {
            None => 0b00,
            Some(c) if c.has_children() => 0b11,
            Some(c) if c.occupied => 0b10, // bit i*2 = 0, bit i*2+1 = 1  → "01" in OctoMap's notation
            Some(_) => 0b01,               // bit i*2 = 1, bit i*2+1 = 0  → "10" (free)
        };
        let (byte, slot) = (i / 4, i % 4);
        bits[byte] |= code << (2 * slot);
    }
    out.extend_from_slice(&bits);
    for c in node.children.iter().flatten() {
        if c.has_children() {
            write_bt_node(c, out);
        }
    }
}

/// Writes the map as an OctoMap `.bt` file.
pub fn write_octomap_bt(path: &Path, map: &dyn MapView) -> Result<()> {
    write_atomic(path, &octomap_bt_bytes(map)?)
}

/// Parses a `.bt` file back into (voxel, occupied) leaves at full depth
/// (for round-trip tests; pruned inner leaves are not expanded).
pub fn parse_octomap_bt(bytes: &[u8]) -> Result<(f32, Vec<(IVec3, bool)>)> {
    let bad = |m: &str| Error::invalid("octomap .bt", m.to_string());
    let data_at = bytes
        .windows(5)
        .position(|w| w == b"data\n")
        .ok_or_else(|| bad("no 'data' line"))?;
    let header = std::str::from_utf8(&bytes[..data_at]).map_err(|_| bad("header is not text"))?;
    let res: f32 = header
        .lines()
        .find_map(|l| l.strip_prefix("res "))
        .and_then(|r| r.trim().parse().ok())
        .ok_or_else(|| bad("no 'res' line"))?;
    let mut leaves = Vec::new();
    let mut pos = data_at + 5;
    if pos < bytes.len() {
        read_bt_node(bytes, &mut pos, IVec3::ZERO, 0, &mut leaves)
            .ok_or_else(|| bad("truncated data"))?;
    }
    Ok((res, leaves))
}

fn read_bt_node(
    bytes: &[u8],
    pos: &mut usize,
    key: IVec3,
    depth: u32,
    out: &mut Vec<(IVec3, bool)>,
) -> Option<()> {
    let b = [*bytes.get(*pos)?, *bytes.get(*pos + 1)?];
    *pos += 2;
    let bit = TREE_DEPTH - 1 - depth;
    for i in 0..8 {
        let code = (b[i / 4] >> (2 * (i % 4))) & 0b11;
        let child = key
            | IVec3::new(
                ((i & 1) as i32) << bit,
                (((i >> 1) & 1) as i32) << bit,
                (((i >> 2) & 1) as i32) << bit,
            );
        match code {
            0b11 => read_bt_node(bytes, pos, child, depth + 1, out)?,
            0b10 | 0b01 if depth + 1 == TREE_DEPTH => {
                out.push((child - IVec3::splat(KEY_OFFSET), code == 0b10))
            }
            _ => {}
        }
    }
    Some(())
}

/// Top-down image of the map over `bounds` (x right, y up in the image):
/// per column within `z_band`, black if any voxel is occupied, white if any is
/// free, grey if all unknown. One pixel per voxel. Returns RGB rows.
pub fn top_down_rgb(map: &dyn MapView, bounds: &Aabb, z_band: (f32, f32)) -> (u32, u32, Vec<u8>) {
    let s = map.voxel_size();
    let lo = floor_ivec3(bounds.min / s);
    let hi = (bounds.max / s).ceil().as_ivec3();
    let (w, h) = ((hi.x - lo.x).max(1) as u32, (hi.y - lo.y).max(1) as u32);
    let (z0, z1) = ((z_band.0 / s).floor() as i32, (z_band.1 / s).ceil() as i32);
    // 0 unknown, 1 free, 2 occupied; row 0 of `columns` is the lowest y,
    // the image's bottom row.
    let columns = map.column_states((lo.x, lo.y), (w, h), (z0, z1));
    let rgb = columns
        .chunks_exact(w as usize)
        .rev()
        .flatten()
        .flat_map(|s| match s {
            2 => [20u8, 20, 20],
            1 => [245, 245, 245],
            _ => [150, 150, 150],
        })
        .collect();
    (w, h, rgb)
}

/// Highest a top-down view looks above the floor, metres: the robot's body
/// (a 0.2 m sphere in a band up to 1.8 m) meets nothing higher, and a sloped
/// or beamed ceiling (the Van Gogh room's comes down to about 3 m under a
/// 3.8 m top) would otherwise cover every column.
pub const TOP_DOWN_MAX_HEIGHT_M: f32 = 2.2;

/// The height band a top-down view of an indoor scene shows: above the floor
/// and below the ceiling (whose voxels would otherwise cover every column),
/// at most [`TOP_DOWN_MAX_HEIGHT_M`] above the floor.
pub fn indoor_band(bounds: &Aabb) -> (f32, f32) {
    let lo = bounds.min.z + 0.15;
    let hi = (bounds.max.z - 0.25).min(bounds.min.z + TOP_DOWN_MAX_HEIGHT_M);
    if hi > lo {
        (lo, hi)
    } else {
        (bounds.min.z, bounds.max.z)
    }
}

/// Nearest-neighbour upscale of an RGB image by an integer factor.
pub fn upscale_rgb(w: u32, h: u32, rgb: &[u8], factor: u32) -> (u32, u32, Vec<u8>) {
    let f = factor.max(1);
    let (nw, nh) = (w * f, h * f);
    let mut out = Vec::with_capacity((nw * nh * 3) as usize);
    for y in 0..nh {
        for x in 0..nw {
            let i = (((y / f) * w + x / f) * 3) as usize;
            out.extend_from_slice(&rgb[i..i + 3]);
        }
    }
    (nw, nh, out)
}

/// Writes the top-down image as PNG, `scale` pixels per voxel.
pub fn write_top_down_png(
    path: &Path,
    map: &dyn MapView,
    bounds: &Aabb,
    z_band: (f32, f32),
    scale: u32,
) -> Result<()> {
    let (w, h, rgb) = top_down_rgb(map, bounds, z_band);
    let (w, h, rgb) = upscale_rgb(w, h, &rgb, scale);
    crate::export::write_rgb_png(path, w, h, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_down_band_stays_under_high_and_low_ceilings() {
        // A 2.4 m room: from above the floor to below the ceiling.
        let room = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 4.0, 2.4));
        let (lo, hi) = indoor_band(&room);
        assert!(
            (lo - 0.15).abs() < 1e-6 && (hi - 2.15).abs() < 1e-6,
            "{lo} {hi}"
        );
        // A 3.8 m top, as the Van Gogh room's: capped at robot height.
        let tall = Aabb::new(Vec3::new(0.0, 0.0, -0.5), Vec3::new(4.0, 4.0, 3.3));
        let (lo, hi) = indoor_band(&tall);
        assert!((lo + 0.35).abs() < 1e-6, "{lo}");
        assert!((hi - (TOP_DOWN_MAX_HEIGHT_M - 0.5)).abs() < 1e-6, "{hi}");
        // Too flat for a band: the whole height.
        let flat = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 4.0, 0.3));
        assert_eq!(indoor_band(&flat), (0.0, 0.3));
    }
}
