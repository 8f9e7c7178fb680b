//! Named procedural scenes: the embedded default, a tiny test scene, and the
//! fixed `proc-10` evaluation suite (stand-in for the 10 HM3D validation
//! scenes of the FrontierNet protocol) and the `proc-dev` development suite
//! (the same sizes from other seeds). Their seeds (10_000..10_009,
//! 20_000..20_009, 10_100, 42, 7) are reserved: training data uses seeds from
//! [`TRAINING_SEED_BASE`] upward. Seeds 30_000..30_009 are the held-out
//! apartments of the prior's evaluation (`scripts/prior_eval.sh`), used by
//! no suite, no training and no tuning.

use super::procedural::ApartmentSpec;

/// Training scenes use seeds ≥ this, disjoint from every named scene.
pub const TRAINING_SEED_BASE: u64 = 1_000_000;

/// A named procedural scene with its episode step budget.
#[derive(Clone, Copy, Debug)]
pub struct NamedScene {
    pub name: &'static str,
    pub spec: ApartmentSpec,
    /// Frames an exploration episode may capture.
    pub step_budget: u32,
    pub description: &'static str,
}

const fn apt(
    seed: u64,
    w: f32,
    l: f32,
    rooms: usize,
    ceiling_m: f32,
    furniture: f32,
    clutter: f32,
) -> ApartmentSpec {
    ApartmentSpec {
        seed,
        size_m: [w, l],
        rooms,
        ceiling_m,
        furniture,
        clutter,
        open_ceiling: false,
        centred: false,
    }
}

/// The embedded default scene of the README's main command.
pub const DEFAULT: NamedScene = NamedScene {
    name: "default",
    spec: apt(42, 9.0, 6.5, 3, 2.6, 0.8, 0.6),
    step_budget: 150,
    description: "3-room flat, 9 x 6.5 m (bundled default)",
};

/// A very small scene for fast tests.
pub const TINY: NamedScene = NamedScene {
    name: "tiny",
    spec: apt(7, 5.0, 4.0, 2, 2.5, 0.5, 0.3),
    step_budget: 60,
    description: "2 rooms, 5 x 4 m (tests)",
};

/// A 20 x 20 m house without a ceiling, centred on the origin: a map larger
/// than one storage binding on llvmpipe, half of whose rays return nothing
/// (issue 11; `scripts/large_map.sh`). Not part of any suite.
pub const HOUSE: NamedScene = NamedScene {
    name: "house",
    spec: ApartmentSpec {
        open_ceiling: true,
        centred: true,
        ..apt(10_100, 20.0, 20.0, 12, 2.8, 0.7, 0.5)
    },
    step_budget: 500,
    description: "20 x 20 m open-ceiling house centred on the origin (large-map tests)",
};

/// The `proc-10` evaluation suite, ordered by size.
pub const PROC_10: [NamedScene; 10] = [
    NamedScene {
        name: "studio",
        spec: apt(10_000, 6.0, 5.0, 2, 2.6, 0.8, 0.5),
        step_budget: 150,
        description: "studio flat with a bathroom",
    },
    NamedScene {
        name: "compact",
        spec: apt(10_001, 7.0, 6.0, 3, 2.5, 0.7, 0.4),
        step_budget: 200,
        description: "compact 3-room flat",
    },
    NamedScene {
        name: "one-bed",
        spec: apt(10_002, 8.5, 6.5, 4, 2.6, 0.8, 0.6),
        step_budget: 250,
        description: "one-bedroom flat",
    },
    NamedScene {
        name: "two-bed",
        spec: apt(10_003, 10.0, 7.0, 5, 2.7, 0.8, 0.6),
        step_budget: 300,
        description: "two-bedroom flat",
    },
    NamedScene {
        name: "office",
        spec: apt(10_004, 11.0, 8.0, 5, 2.8, 0.9, 0.8),
        step_budget: 300,
        description: "office floor with shelves",
    },
    NamedScene {
        name: "cluttered",
        spec: apt(10_005, 9.0, 7.5, 4, 2.6, 1.0, 1.0),
        step_budget: 300,
        description: "densely furnished and cluttered",
    },
    NamedScene {
        name: "long",
        spec: apt(10_006, 14.0, 5.0, 5, 2.6, 0.7, 0.5),
        step_budget: 350,
        description: "long flat, rooms in a row",
    },
    NamedScene {
        name: "family",
        spec: apt(10_007, 12.0, 9.0, 6, 2.7, 0.8, 0.7),
        step_budget: 400,
        description: "family flat, 6 rooms",
    },
    NamedScene {
        name: "large",
        spec: apt(10_008, 14.0, 11.0, 7, 2.9, 0.7, 0.6),
        step_budget: 500,
        description: "large flat, 7 rooms",
    },
    NamedScene {
        name: "warren",
        spec: apt(10_009, 13.0, 10.0, 9, 2.5, 0.6, 0.5),
        step_budget: 500,
        description: "many small rooms",
    },
];

/// The `proc-dev` development suite: the same sizes, room counts, budgets
/// and furnishing as `proc-10`, from seeds 20_000..20_009 used nowhere else.
/// Tune thresholds and rules on this suite (and on training scenes); `proc-10`
/// is the test suite, run only to report.
pub const PROC_DEV: [NamedScene; 10] = [
    dev(0, "dev-studio", "studio flat with a bathroom (dev)"),
    dev(1, "dev-compact", "compact 3-room flat (dev)"),
    dev(2, "dev-one-bed", "one-bedroom flat (dev)"),
    dev(3, "dev-two-bed", "two-bedroom flat (dev)"),
    dev(4, "dev-office", "office floor with shelves (dev)"),
    dev(5, "dev-cluttered", "densely furnished and cluttered (dev)"),
    dev(6, "dev-long", "long flat, rooms in a row (dev)"),
    dev(7, "dev-family", "family flat, 6 rooms (dev)"),
    dev(8, "dev-large", "large flat, 7 rooms (dev)"),
    dev(9, "dev-warren", "many small rooms (dev)"),
];

/// First seed of `proc-dev`.
pub const DEV_SEED_BASE: u64 = 20_000;

/// `proc-dev` scene `i`: `proc-10` scene `i` with seed 20_000 + i.
const fn dev(i: usize, name: &'static str, description: &'static str) -> NamedScene {
    let test = PROC_10[i];
    NamedScene {
        name,
        spec: ApartmentSpec {
            seed: DEV_SEED_BASE + i as u64,
            ..test.spec
        },
        step_budget: test.step_budget,
        description,
    }
}

/// Looks up a named scene (`default`, `tiny`, `house`, a `proc-10` or a `proc-dev` name).
pub fn named_scene(name: &str) -> Option<NamedScene> {
    all_named().into_iter().find(|s| s.name == name)
}

/// Every named scene.
pub fn all_named() -> Vec<NamedScene> {
    [DEFAULT, TINY, HOUSE]
        .into_iter()
        .chain(PROC_10)
        .chain(PROC_DEV)
        .collect()
}
