//! What the CLI commands do, as library calls (the CLI only parses flags).
//! Each job returns a serialisable summary that the CLI prints as JSON.

pub mod anomalies;
pub mod bench;
pub mod explore;
pub mod log_map;
pub mod map;
pub mod next_view;
pub mod profile;
pub mod profile_net;
pub mod render;
pub mod scene;
pub mod topdown;

pub use map::{MapJob, MapSummary, map};
pub use profile::{MapProfile, RenderProfile, profile_map, profile_poses, profile_render};
pub use render::{RenderDevice, RenderJob, render};
pub use scene::{SceneInfo, scene_export, scene_info};
