//! Exploration policies behind one small trait: SCAGE (scene anomalies),
//! classic frontier exploration (Yamauchi 1997) and NBVP (receding-horizon
//! next-best-view, Bircher et al. 2016). FrontierNet needs its trained 2D
//! network, which is not available offline, so it is not included.

pub mod frontier;
pub mod nbvp;
pub mod scage;

use glam::Vec3;

use crate::error::Result;
use crate::explore::World;
use crate::plan::clearance::ClearanceGrid;
use crate::sensor::camera::Pose;

/// Where to go next: the final view and the path there (robot position first).
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    pub pose: Pose,
    pub path: Vec<Vec3>,
    /// Turn a full circle on arrival (frontier exploration).
    pub look_around: bool,
}

/// What a policy sees when asked for a target.
pub struct PlanInput<'w, 'a> {
    pub world: &'w mut World<'a>,
    /// Known-free clearance of the current map.
    pub grid: &'w ClearanceGrid,
    /// Seed for this iteration's random choices.
    pub seed: u64,
    pub iteration: u32,
}

/// An exploration policy.
pub trait Policy {
    fn name(&self) -> &str;
    /// The next target, or `None` when there is nothing worth going to.
    fn next_target(&mut self, input: &mut PlanInput) -> Result<Option<Target>>;
}

/// Policies by name, for the CLI and the bench.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
pub enum PolicyKind {
    Scage,
    Frontier,
    Nbvp,
}

impl PolicyKind {
    pub fn label(self) -> &'static str {
        match self {
            PolicyKind::Scage => "scage",
            PolicyKind::Frontier => "frontier",
            PolicyKind::Nbvp => "nbvp",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s.trim() {
            "scage" => Some(PolicyKind::Scage),
            "frontier" => Some(PolicyKind::Frontier),
            "nbvp" => Some(PolicyKind::Nbvp),
            _ => None,
        }
    }
}
