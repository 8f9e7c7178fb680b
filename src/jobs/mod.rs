//! What the CLI commands do, as library calls (the CLI only parses flags).
//! Each job returns a serialisable summary that the CLI prints as JSON.

pub mod anomalies;
pub mod explore;
pub mod map;
pub mod profile;
pub mod profile_net;
pub mod render;
pub mod scene;

pub use map::{MapJob, MapSummary, map};
pub use profile::{MapProfile, RenderProfile, profile_map, profile_poses, profile_render};
pub use render::{Device, RenderJob, render};
pub use scene::{SceneInfo, scene_export, scene_info};

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>14} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}
