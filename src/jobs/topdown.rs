//! Top-down pictures of an episode: the map between floor and ceiling
//! (black occupied, white free, grey unknown), with the trajectory, the
//! camera frustum, and what the policy weighed, plus a legend and a 1 m
//! scale bar. `topdown.png` is the last frame of `episode.gif` without the
//! plan overlay.
//!
//! Pixel frame: x to the right = world +X, y down = world −Y; `px_per_m`
//! pixels per metre, the image's top-left corner at (bounds.min.x, bounds.max.y).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use glam::Vec3;
use plotters::prelude::*;

use crate::episode::{EpisodeObserver, FrameView, StepRecord};
use crate::error::{Error, Result};
use crate::export::depth_png::turbo;
use crate::export::palette::Palette;
use crate::export::plot::{FONT_FAMILY, register_font};
use crate::geom::Aabb;
use crate::map::MapView;
use crate::map::export::{indoor_band, top_down_rgb, upscale_rgb};
use crate::policy::Target;
use crate::sensor::camera::{Intrinsics, Pose};

/// Colours of the overlay.
const CLUSTER: RGBColor = RGBColor(220, 0, 160);
const CANDIDATE: RGBColor = RGBColor(255, 140, 0);
const CHOSEN: RGBColor = RGBColor(0, 170, 60);
const PATH: RGBColor = RGBColor(0, 150, 230);
const FRUSTUM: RGBColor = RGBColor(230, 40, 40);
const START: RGBColor = RGBColor(0, 140, 0);

/// A top-down RGB image of a map and the transform into it.
pub struct TopDown {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    scale: u32,
    voxel_m: f32,
    lo: Vec3,
    hi_y: f32,
}

impl TopDown {
    /// The map inside `bounds`, `scale` pixels per voxel.
    pub fn of_map(map: &dyn MapView, bounds: &Aabb, scale: u32) -> Self {
        let (w, h, rgb) = top_down_rgb(map, bounds, indoor_band(bounds));
        let (width, height, rgb) = upscale_rgb(w, h, &rgb, scale);
        let s = map.voxel_size();
        Self {
            width,
            height,
            rgb,
            scale,
            voxel_m: s,
            lo: (bounds.min / s).floor(),
            hi_y: (bounds.max.y / s).ceil(),
        }
    }

    /// Pixels per metre.
    pub fn px_per_m(&self) -> f32 {
        self.scale as f32 / self.voxel_m
    }

    /// Pixel of a world point.
    pub fn px(&self, p: Vec3) -> (i32, i32) {
        let x = (p.x / self.voxel_m - self.lo.x) * self.scale as f32;
        let y = (self.hi_y - p.y / self.voxel_m) * self.scale as f32;
        (x.round() as i32, y.round() as i32)
    }

    /// Draws with plotters onto the image (pixel coordinates).
    fn draw(
        &mut self,
        f: impl FnOnce(
            &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
            &dyn Fn(Vec3) -> (i32, i32),
        ),
    ) {
        register_font();
        let (w, h) = (self.width, self.height);
        let px = {
            let t = TopDown {
                width: w,
                height: h,
                rgb: Vec::new(),
                scale: self.scale,
                voxel_m: self.voxel_m,
                lo: self.lo,
                hi_y: self.hi_y,
            };
            move |p: Vec3| t.px(p)
        };
        let area = BitMapBackend::with_buffer(&mut self.rgb, (w, h)).into_drawing_area();
        f(&area, &px);
        let _ = area.present();
    }

    /// The trajectory so far, coloured by time (blue early, red late), and the start.
    pub fn draw_trajectory(&mut self, records: &[StepRecord], total_steps: usize) {
        self.draw(|area, px| {
            let n = total_steps.max(2) as f32;
            for (k, pair) in records.windows(2).enumerate() {
                let c = turbo(k as f32 / (n - 1.0));
                let c = RGBColor(c[0], c[1], c[2]);
                let _ = area.draw(&PathElement::new(
                    vec![px(pair[0].position), px(pair[1].position)],
                    c.stroke_width(2),
                ));
            }
            if let Some(first) = records.first() {
                let _ = area.draw(&Circle::new(px(first.position), 5, START.filled()));
            }
        });
    }

    /// Camera positions in time order (a sensor log's trajectory), coloured
    /// like [`Self::draw_trajectory`], the first marked as the start.
    pub fn draw_positions(&mut self, positions: &[Vec3]) {
        self.draw(|area, px| {
            let n = positions.len().max(2) as f32;
            for (k, pair) in positions.windows(2).enumerate() {
                let c = turbo(k as f32 / (n - 1.0));
                let c = RGBColor(c[0], c[1], c[2]);
                let _ = area.draw(&PathElement::new(
                    vec![px(pair[0]), px(pair[1])],
                    c.stroke_width(2),
                ));
            }
            if let Some(first) = positions.first() {
                let _ = area.draw(&Circle::new(px(*first), 5, START.filled()));
            }
        });
    }

    /// The camera's horizontal field of view at `pose`, drawn to 1.5 m.
    pub fn draw_frustum(&mut self, pose: &Pose, k: &Intrinsics) {
        self.draw(|area, px| {
            let half = 0.5 * k.hfov_rad();
            let o = pose.position;
            let ray = |a: f32| {
                let yaw = pose.yaw_rad + a;
                o + Vec3::new(yaw.cos(), yaw.sin(), 0.0) * 1.5
            };
            let poly = vec![px(o), px(ray(half)), px(ray(-half))];
            let _ = area.draw(&Polygon::new(poly.clone(), FRUSTUM.mix(0.25).filled()));
            let _ = area.draw(&PathElement::new(
                vec![poly[1], poly[0], poly[2]],
                FRUSTUM.stroke_width(2),
            ));
            let _ = area.draw(&Circle::new(px(o), 4, FRUSTUM.filled()));
        });
    }

    /// What the policy weighed: clusters, candidates, the branch or chosen
    /// frontier, the path and the chosen view.
    pub fn draw_plan(&mut self, target: &Target) {
        let ppm = self.px_per_m();
        self.draw(|area, px| {
            let o = &target.overlay;
            for (anchor, r) in &o.clusters {
                let radius = ((r.max(0.1)) * ppm).round() as i32;
                let _ = area.draw(&Circle::new(px(*anchor), radius, CLUSTER.stroke_width(2)));
            }
            for c in &o.candidates {
                let (x, y) = px(*c);
                let _ = area.draw(&Rectangle::new(
                    [(x - 3, y - 3), (x + 3, y + 3)],
                    CANDIDATE.filled(),
                ));
            }
            if o.branch.len() > 1 {
                let pts: Vec<(i32, i32)> = o.branch.iter().map(|p| px(*p)).collect();
                let _ = area.draw(&PathElement::new(pts, CLUSTER.stroke_width(2)));
            } else if let Some(f) = o.branch.first() {
                let _ = area.draw(&Cross::new(px(*f), 7, CLUSTER.stroke_width(3)));
            }
            let path: Vec<(i32, i32)> = target.path.iter().map(|p| px(*p)).collect();
            let _ = area.draw(&PathElement::new(path, PATH.stroke_width(2)));
            let _ = area.draw(&Circle::new(
                px(target.pose.position),
                7,
                CHOSEN.stroke_width(3),
            ));
        });
    }

    /// The legend (`items`: colour and label, under an optional caption) and
    /// a 1 m scale bar, in a white strip added below the map so that they
    /// hide none of it.
    pub fn draw_legend(&mut self, items: &[([u8; 3], &str)], caption: Option<&str>) {
        const LINE: i32 = 16;
        const CHAR_PX: i32 = 7;
        let ppm = self.px_per_m();
        // Entries in as many columns as fit the width, under an optional caption.
        let entry_w = 26
            + items
                .iter()
                .map(|(_, l)| l.chars().count() as i32 * CHAR_PX)
                .max()
                .unwrap_or(40)
            + 12;
        let columns = ((self.width as i32 - 8) / entry_w).clamp(1, items.len().max(1) as i32);
        let item_rows = (items.len() as u32).div_ceil(columns as u32) as i32;
        let rows = item_rows + caption.is_some() as i32 + 1;
        let (map_w, map_h) = (self.width as i32, self.height as i32);
        self.extend_below((rows * LINE + 8) as u32);
        self.draw(|area, _| {
            let font = (FONT_FAMILY, 13).into_font();
            let _ = area.draw(&plotters::element::PathElement::new(
                vec![(0, map_h), (map_w, map_h)],
                BLACK.stroke_width(1),
            ));
            let mut y = map_h + 4;
            if let Some(c) = caption {
                let _ = area.draw(&Text::new(
                    c.to_string(),
                    (10, y),
                    font.clone().color(&BLACK),
                ));
                y += LINE;
            }
            for (i, (c, label)) in items.iter().enumerate() {
                let (col, row) = (i as i32 % columns, i as i32 / columns);
                let (x, y) = (10 + col * entry_w, y + row * LINE);
                let color = RGBColor(c[0], c[1], c[2]);
                let _ = area.draw(&Rectangle::new(
                    [(x, y + 2), (x + 10, y + 12)],
                    color.filled(),
                ));
                let _ = area.draw(&Rectangle::new(
                    [(x, y + 2), (x + 10, y + 12)],
                    BLACK.stroke_width(1),
                ));
                let _ = area.draw(&Text::new(
                    label.to_string(),
                    (x + 16, y),
                    font.clone().color(&BLACK),
                ));
            }
            // Scale bar, 1 m, on the last row.
            let bar = ppm.round() as i32;
            let y0 = y + item_rows * LINE + 6;
            let _ = area.draw(&Rectangle::new(
                [(10, y0), (10 + bar, y0 + 4)],
                BLACK.filled(),
            ));
            let _ = area.draw(&Text::new(
                "1 m".to_string(),
                (16 + bar, y0 - 5),
                font.color(&BLACK),
            ));
        });
    }

    /// Adds `rows` white pixel rows below the map (the map's pixel frame is unchanged).
    fn extend_below(&mut self, rows: u32) {
        self.rgb
            .resize(self.rgb.len() + (self.width * rows * 3) as usize, 255);
        self.height += rows;
    }
}

/// The legend of the map's colours and the trajectory.
pub const MAP_LEGEND: [([u8; 3], &str); 5] = [
    ([20, 20, 20], "occupied"),
    ([245, 245, 245], "free"),
    ([150, 150, 150], "unknown"),
    ([40, 120, 255], "trajectory (blue early, red late)"),
    ([0, 140, 0], "start"),
];

/// The overlay's legend (`episode.gif`).
pub const PLAN_LEGEND: [([u8; 3], &str); 5] = [
    ([230, 40, 40], "camera and field of view"),
    ([220, 0, 160], "anomaly clusters / tree branch / frontier"),
    ([255, 140, 0], "candidate views / frontiers"),
    ([0, 170, 60], "chosen view"),
    ([0, 150, 230], "planned path"),
];

/// Pixels per voxel so the picture's longer side is about `target_px`.
pub fn scale_for(bounds: &Aabb, voxel_m: f32, target_px: u32) -> u32 {
    let side = (bounds.max - bounds.min).truncate().max_element() / voxel_m;
    ((target_px as f32 / side.max(1.0)).floor() as u32).clamp(1, 6)
}

/// Writes `topdown.png`: the final map, the trajectory, a legend and a scale bar.
pub fn write_topdown_png(
    path: &Path,
    map: &dyn MapView,
    bounds: &Aabb,
    records: &[StepRecord],
) -> Result<()> {
    let mut img = TopDown::of_map(map, bounds, scale_for(bounds, map.voxel_size(), 900));
    img.draw_trajectory(records, records.len());
    img.draw_legend(&MAP_LEGEND, None);
    crate::export::write_rgb_png(path, img.width, img.height, &img.rgb)
}

/// Writes `episode.gif` while the episode runs: about `max_frames` frames
/// over the episode's step budget (the first, every few steps, the last), the map as it was then, the trajectory so far, the
/// camera's frustum, and the plan being followed. Frames use one fixed
/// palette ([`gif_palette`]) that holds the map's and the overlay's colours
/// exactly.
pub struct EpisodeGif {
    path: PathBuf,
    tmp: PathBuf,
    /// Frames go to a writer thread that quantises and LZW-encodes them
    /// (as long as drawing a frame), so the episode does not wait for it.
    frames_tx: Option<std::sync::mpsc::SyncSender<RgbFrame>>,
    writer: Option<std::thread::JoinHandle<Result<()>>>,
    max_frames: u32,
    frames: usize,
}

/// Delay between `episode.gif`'s frames, milliseconds.
const GIF_DELAY_MS: u32 = 120;

/// One drawn frame on its way to the writer thread.
struct RgbFrame {
    width: u16,
    height: u16,
    rgb: Vec<u8>,
}

/// The colours `episode.gif` shows exactly: the map's, the trajectory's
/// start, the overlay's, and the legend strip's black and white.
pub fn gif_palette() -> &'static Palette {
    static PALETTE: std::sync::OnceLock<Palette> = std::sync::OnceLock::new();
    PALETTE.get_or_init(|| {
        let mut exact: Vec<[u8; 3]> = vec![[0, 0, 0], [255, 255, 255]];
        exact.extend(MAP_LEGEND.iter().chain(PLAN_LEGEND.iter()).map(|(c, _)| *c));
        Palette::new(&exact)
    })
}

impl EpisodeGif {
    /// About `max_frames` frames over the episode's budget (the frames say it).
    pub fn new(path: &Path, max_frames: u32) -> Result<Self> {
        let tmp = path.with_extension("gif.tmp");
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        // Two frames in flight at most: the episode waits rather than
        // queueing pictures faster than they are written.
        let (frames_tx, frames_rx) = std::sync::mpsc::sync_channel(2);
        let (gif_path, tmp_path) = (path.to_path_buf(), tmp.clone());
        let writer = std::thread::spawn(move || {
            crate::priority::lower_this_threads_priority();
            write_frames(&gif_path, &tmp_path, BufWriter::new(file), frames_rx)
        });
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            frames_tx: Some(frames_tx),
            writer: Some(writer),
            max_frames: max_frames.max(1),
            frames: 0,
        })
    }

    /// Finishes the file (waits for the writer, renames it into place).
    pub fn finish(mut self) -> Result<usize> {
        if let Err(e) = self.join_writer() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(e);
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        Ok(self.frames)
    }

    /// Closes the frame queue and waits for the writer's result.
    fn join_writer(&mut self) -> Result<()> {
        self.frames_tx = None;
        match self.writer.take() {
            Some(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            None => Ok(()),
        }
    }

    /// Queues one RGB picture as a frame; the first frame sets the GIF's size.
    fn push(&mut self, width: u32, height: u32, rgb: Vec<u8>) -> Result<()> {
        let too_big = || {
            Error::invalid(
                "episode.gif",
                format!("a {width} x {height} frame; a GIF holds at most 65535 x 65535 pixels"),
            )
        };
        let frame = RgbFrame {
            width: u16::try_from(width).map_err(|_| too_big())?,
            height: u16::try_from(height).map_err(|_| too_big())?,
            rgb,
        };
        let sent = self.frames_tx.as_ref().map(|tx| tx.send(frame));
        match sent {
            Some(Ok(())) => Ok(()),
            // The writer stopped: its error says why.
            _ => {
                self.join_writer()?;
                Err(Error::invalid(
                    "episode.gif",
                    "its writer thread stopped before the episode ended",
                ))
            }
        }
    }
}

/// The writer thread: quantises each frame to [`gif_palette`] and appends it;
/// the first frame sets the GIF's size. Ends when the queue closes.
fn write_frames(
    path: &Path,
    tmp: &Path,
    file: BufWriter<File>,
    frames: std::sync::mpsc::Receiver<RgbFrame>,
) -> Result<()> {
    let gif_error =
        |e: gif::EncodingError| Error::decode(path.display().to_string(), "writing GIF", e);
    let mut file = Some(file);
    let mut encoder: Option<gif::Encoder<BufWriter<File>>> = None;
    for f in frames {
        if encoder.is_none() {
            let out = file.take().expect("a file until the first frame");
            let mut enc = gif::Encoder::new(out, f.width, f.height, gif_palette().rgb())
                .map_err(gif_error)?;
            enc.set_repeat(gif::Repeat::Infinite).map_err(gif_error)?;
            encoder = Some(enc);
        }
        let mut frame = gif::Frame::from_indexed_pixels(
            f.width,
            f.height,
            gif_palette().quantise(&f.rgb),
            None,
        );
        frame.delay = (GIF_DELAY_MS / 10) as u16;
        encoder
            .as_mut()
            .expect("set above")
            .write_frame(&frame)
            .map_err(gif_error)?;
    }
    let mut out = match (encoder, file) {
        (Some(enc), _) => enc.into_inner().map_err(gif_error)?,
        (None, Some(out)) => out,
        (None, None) => unreachable!("the file goes into the encoder"),
    };
    out.flush().map_err(|e| Error::io(tmp, e))
}

impl EpisodeObserver for EpisodeGif {
    fn frame(&mut self, v: &FrameView) -> Result<()> {
        let every = v.budget.div_ceil(self.max_frames).max(1);
        if !(v.step.is_multiple_of(every) || v.step == v.budget || v.step == 1) {
            return Ok(());
        }
        let b = v.explore_box;
        let mut img = TopDown::of_map(v.map, &b, scale_for(&b, v.map.voxel_size(), 600));
        img.draw_trajectory(v.records, v.budget as usize);
        if let Some(t) = v.target {
            img.draw_plan(t);
        }
        img.draw_frustum(&v.robot, v.intrinsics);
        let coverage = v.records.last().map(|r| r.coverage).unwrap_or(0.0);
        let caption = format!(
            "step {}/{}  coverage {:.1} %",
            v.step,
            v.budget,
            100.0 * coverage
        );
        img.draw_legend(&PLAN_LEGEND, Some(&caption));
        self.push(img.width, img.height, img.rgb)?;
        self.frames += 1;
        Ok(())
    }
}

impl Drop for EpisodeGif {
    fn drop(&mut self) {
        // An episode that failed leaves no half-written GIF behind.
        if self.writer.is_some() {
            let _ = self.join_writer();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames queued to the writer thread all land, in order, when the GIF
    /// is finished; a GIF dropped unfinished (a failed episode) leaves
    /// neither the file nor its temporary behind.
    #[test]
    fn the_writer_thread_writes_every_frame_and_a_dropped_gif_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("scage-gif-test-{}", std::process::id()));
        let path = dir.join("episode.gif");
        let mut gif = EpisodeGif::new(&path, 10).unwrap();
        let (w, h) = (7u32, 5u32);
        let shades = [[20u8, 20, 20], [245, 245, 245], [150, 150, 150]];
        for s in shades {
            gif.push(w, h, s.repeat((w * h) as usize)).unwrap();
        }
        assert_eq!(
            gif.finish().unwrap(),
            0,
            "push does not count frames; frame() does"
        );
        use image::AnimationDecoder;
        let file = std::io::BufReader::new(File::open(&path).unwrap());
        let frames = image::codecs::gif::GifDecoder::new(file)
            .unwrap()
            .into_frames()
            .collect_frames()
            .unwrap();
        assert_eq!(frames.len(), 3);
        for (f, s) in frames.iter().zip(shades) {
            assert_eq!(f.buffer().dimensions(), (w, h));
            assert_eq!(&f.buffer().get_pixel(3, 2).0[..3], &s);
        }
        let unfinished = dir.join("failed.gif");
        let mut gif = EpisodeGif::new(&unfinished, 10).unwrap();
        gif.push(w, h, shades[0].repeat((w * h) as usize)).unwrap();
        drop(gif);
        assert!(!unfinished.exists() && !unfinished.with_extension("gif.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
