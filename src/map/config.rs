//! Parameters of the voxel map (OctoMap's occupancy semantics by default).

use crate::error::{Error, Result};
use crate::gpu::types::GpuMapParams;

use super::voxel::LOGODDS_SCALE;

/// Longest ray the integer DDA accepts, in voxels per axis.
pub const MAX_RAY_VOXELS: u32 = 2048;

/// Voxel map settings. Probabilities are OctoMap's defaults.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapConfig {
    /// Edge of a voxel, metres (0.005..=1).
    pub voxel_size_m: f32,
    /// Occupancy probability update for a voxel a ray ended in.
    pub prob_hit: f32,
    /// Update for a voxel a ray passed through.
    pub prob_miss: f32,
    /// Clamping bounds of the occupancy probability.
    pub clamp_min: f32,
    pub clamp_max: f32,
    /// A voxel is occupied when its probability is at least this.
    pub occupied_threshold: f32,
    /// Initial slots of the block table (8³ voxels each) and of the point store.
    pub initial_blocks: u32,
    pub initial_points: u32,
    /// Tables grow (double) when more than this fraction of slots is used.
    pub max_load: f32,
    /// Refuse to grow the GPU map beyond this many bytes.
    pub max_gpu_bytes: u64,
    /// Hash probes before an insert gives up and the table grows.
    pub max_probes: u32,
    /// Cast one ray per distinct end voxel and kind per frame, to the voxel's
    /// centre (OctoMap's `insertPointCloud(..., discretize = true)`), instead
    /// of one per pixel. Much faster at 480×480; P̃ still gets every return.
    pub discretize: bool,
    /// Largest storage binding to use, bytes (`None`: the adapter's). A
    /// block table larger than this is split over up to `BLOCK_SHARDS`
    /// bindings; tests set it small to force the split.
    #[serde(default)]
    pub binding_limit_bytes: Option<u64>,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            voxel_size_m: 0.05,
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
            occupied_threshold: 0.5,
            initial_blocks: 8192,
            initial_points: 1 << 16,
            max_load: 0.6,
            max_gpu_bytes: 2 << 30,
            max_probes: 256,
            discretize: true,
            binding_limit_bytes: None,
        }
    }
}

/// Hit probability of the carving sensor model ([`MapConfig::carving`]).
pub const CARVE_PROB_HIT: f32 = 0.6;
/// Miss probability of the carving sensor model ([`MapConfig::carving`]).
pub const CARVE_PROB_MISS: f32 = 0.3;

/// ln(p / (1 - p)) in 1/1024 units, rounded.
pub fn logodds_fixed(p: f32) -> i32 {
    ((p / (1.0 - p)).ln() * LOGODDS_SCALE).round() as i32
}

impl MapConfig {
    /// Rejects values outside their documented ranges, naming the field.
    pub fn validate(&self) -> Result<()> {
        let v = self.voxel_size_m;
        if !(v.is_finite() && (0.005..=1.0).contains(&v)) {
            return Err(Error::invalid(
                "map.voxel_size_m",
                format!("{v}; expected 0.005..=1 m"),
            ));
        }
        for (name, p) in [
            ("map.prob_hit", self.prob_hit),
            ("map.prob_miss", self.prob_miss),
            ("map.clamp_min", self.clamp_min),
            ("map.clamp_max", self.clamp_max),
            ("map.occupied_threshold", self.occupied_threshold),
        ] {
            if !(p > 0.0 && p < 1.0) {
                return Err(Error::invalid(
                    name,
                    format!("{p}; expected a probability in (0, 1)"),
                ));
            }
        }
        if self.prob_hit <= 0.5 || self.prob_miss >= 0.5 {
            return Err(Error::invalid(
                "map.prob_hit/prob_miss",
                "a hit must raise (> 0.5) and a miss lower (< 0.5) the occupancy",
            ));
        }
        if self.clamp_min >= self.clamp_max {
            return Err(Error::invalid(
                "map.clamp_min",
                "must be below map.clamp_max",
            ));
        }
        if !(self.max_load > 0.05 && self.max_load <= 0.9) {
            return Err(Error::invalid(
                "map.max_load",
                format!("{}; expected 0.05..=0.9", self.max_load),
            ));
        }
        for (name, n) in [
            ("map.initial_blocks", self.initial_blocks),
            ("map.initial_points", self.initial_points),
        ] {
            if !(16..=1 << 28).contains(&n) {
                return Err(Error::invalid(
                    name,
                    format!("{n}; expected 16..=2^28 slots"),
                ));
            }
        }
        if self.max_probes < 8 {
            return Err(Error::invalid("map.max_probes", "expected at least 8"));
        }
        if let Some(b) = self.binding_limit_bytes
            && b < 1 << 16
        {
            return Err(Error::invalid(
                "map.binding_limit_bytes",
                format!("{b}; expected at least 65536 bytes"),
            ));
        }
        Ok(())
    }

    /// The same map with the carving sensor model (beyond the paper; label
    /// suffix `+carve`): a miss lowers the log-odds twice as much as a hit
    /// raises them ([`CARVE_PROB_HIT`] 0.6 → +0.41, [`CARVE_PROB_MISS`]
    /// 0.3 → −0.85), the reverse of OctoMap's defaults (+0.85, −0.41).
    ///
    /// Why: with OctoMap's model a voxel that frames hit stays occupied as
    /// long as no more than about two frames per hit passed through it.
    /// A depth estimate whose scale is off by a few per cent per frame hits
    /// voxels two and three in front of a wall about as often as later
    /// frames pass through them, so the wall grows a band of occupied
    /// voxels into free space (on noisy `proc:dev-large`, 200 NBVP steps:
    /// 2.5 % of the free space occupied two or more voxels from any
    /// surface, against none on exact depth) and narrows doorways. With
    /// misses weighing double, a voxel must be hit in more than two of
    /// every three frames that reach it to stay occupied: the band is
    /// carved (0.75 %), and more of a wall's surface voxels read free (36 %
    /// against 11 % on exact depth). Chosen by that reasoning for noisy
    /// depth, not tuned. On proc-dev (the tuning suite) it removes about
    /// 85 % of the band in both NBVP and `scage+split+blind` but neither
    /// explores better: no paired difference is significant, and
    /// `scage+split+blind+carve*` loses 2.8 points of coverage (n.s.;
    /// docs/benchmarks.md, "A carving sensor model for noisy depth"). An
    /// option for a more correct map, not a default.
    pub fn carving(self) -> Self {
        Self {
            prob_hit: CARVE_PROB_HIT,
            prob_miss: CARVE_PROB_MISS,
            ..self
        }
    }

    /// Fixed-point units per metre (16 per voxel).
    pub fn fixed_per_m(&self) -> f32 {
        super::voxel::fixed_per_m(self.voxel_size_m)
    }

    pub fn l_hit(&self) -> i32 {
        logodds_fixed(self.prob_hit)
    }
    pub fn l_miss(&self) -> i32 {
        logodds_fixed(self.prob_miss)
    }
    pub fn l_min(&self) -> i32 {
        logodds_fixed(self.clamp_min)
    }
    pub fn l_max(&self) -> i32 {
        logodds_fixed(self.clamp_max)
    }
    pub fn l_occ(&self) -> i32 {
        logodds_fixed(self.occupied_threshold)
    }

    /// Checks a sensor range is short enough for the integer DDA.
    pub fn check_range(&self, max_depth_m: f32) -> Result<()> {
        if !(max_depth_m.is_finite() && max_depth_m > 0.0) {
            return Err(Error::invalid(
                "sensor range",
                format!("{max_depth_m} m; expected > 0"),
            ));
        }
        // Corner rays are up to ~2x longer than the z-depth range.
        let voxels = 2.0 * max_depth_m / self.voxel_size_m;
        if voxels > MAX_RAY_VOXELS as f32 {
            return Err(Error::invalid(
                "sensor range",
                format!(
                    "{max_depth_m} m is {voxels:.0} voxels of {} m; the map's rays are limited to {MAX_RAY_VOXELS} voxels",
                    self.voxel_size_m
                ),
            ));
        }
        Ok(())
    }

    /// GPU parameters for table masks and a dispatch.
    pub fn to_gpu(
        &self,
        block_capacity: u32,
        point_capacity: u32,
        frame_id: u32,
        ray_count: u32,
        frame_origin: u32,
    ) -> GpuMapParams {
        GpuMapParams {
            voxel_size_m: self.voxel_size_m,
            fixed_per_m: self.fixed_per_m(),
            block_mask: block_capacity - 1,
            point_mask: point_capacity - 1,
            max_probes: self.max_probes,
            frame_id,
            l_hit: self.l_hit(),
            l_miss: self.l_miss(),
            l_min: self.l_min(),
            l_max: self.l_max(),
            l_occ: self.l_occ(),
            ray_count,
            frame_origin,
            max_ray_fixed: MAX_RAY_VOXELS * 16,
            first_ray: 0,
            discretize: self.discretize as u32,
            sync_frame: 0,
            _pad: [0; 3],
        }
    }
}
