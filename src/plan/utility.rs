//! utility: ranks validated views. The paper's `u(T_k) = g(T_k) · s̄_k /
//! max(‖P_robot − P_cam,k‖, ε)` with g the information gain (m³) from the
//! info-gain kernel, and the ablations `s̄`, `s̄/d`, `g/d` (≈ NBVP-style).
//! Optional two-step lookahead: u(T_k) + γ · max_{j≠k} u_from_k(T_j), where
//! u_from_k measures the distance from T_k's camera position.

use glam::Vec3;

/// Which utility ranks the views.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
pub enum UtilityKind {
    /// s̄
    #[value(name = "s")]
    S,
    /// s̄ / d
    #[value(name = "s/d")]
    SOverD,
    /// g / d
    #[value(name = "g/d")]
    GOverD,
    /// g · s̄ / d (the paper's)
    #[default]
    #[value(name = "g*s/d")]
    GSOverD,
}

impl UtilityKind {
    pub fn label(self) -> &'static str {
        match self {
            UtilityKind::S => "s",
            UtilityKind::SOverD => "s/d",
            UtilityKind::GOverD => "g/d",
            UtilityKind::GSOverD => "g*s/d",
        }
    }
}

/// Minimum distance in the denominator, metres.
pub const EPSILON_M: f32 = 0.5;

/// One candidate's inputs to the utility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scored {
    pub position: Vec3,
    pub gain_m3: f64,
    pub mean_score: f32,
}

pub fn utility(kind: UtilityKind, c: &Scored, from: Vec3) -> f64 {
    let d = from.distance(c.position).max(EPSILON_M) as f64;
    let s = c.mean_score as f64;
    match kind {
        UtilityKind::S => s,
        UtilityKind::SOverD => s / d,
        UtilityKind::GOverD => c.gain_m3 / d,
        UtilityKind::GSOverD => c.gain_m3 * s / d,
    }
}

/// Candidates ordered best first (indices), with an optional lookahead weight γ.
pub fn rank(
    kind: UtilityKind,
    cands: &[Scored],
    robot: Vec3,
    lookahead_gamma: Option<f64>,
) -> Vec<(usize, f64)> {
    let mut u: Vec<(usize, f64)> = cands
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let first = utility(kind, c, robot);
            let second = lookahead_gamma.map_or(0.0, |g| {
                g * cands
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != k)
                    .map(|(_, cj)| utility(kind, cj, c.position))
                    .fold(0.0, f64::max)
            });
            (k, first + second)
        })
        .collect();
    u.sort_by(|a, b| {
        b.1.partial_cmp(&a.1)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.0.cmp(&b.0))
    });
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utilities_trade_gain_score_and_distance() {
        let near_small = Scored {
            position: Vec3::new(1.0, 0.0, 0.0),
            gain_m3: 1.0,
            mean_score: 0.9,
        };
        let far_big = Scored {
            position: Vec3::new(8.0, 0.0, 0.0),
            gain_m3: 20.0,
            mean_score: 0.6,
        };
        let r = Vec3::ZERO;
        let c = [near_small, far_big];
        assert_eq!(rank(UtilityKind::S, &c, r, None)[0].0, 0);
        assert_eq!(rank(UtilityKind::GOverD, &c, r, None)[0].0, 1);
        assert_eq!(rank(UtilityKind::GSOverD, &c, r, None)[0].0, 1);
        assert_eq!(rank(UtilityKind::SOverD, &c, r, None)[0].0, 0);
        // ε caps the bonus of very close views.
        let here = Scored {
            position: Vec3::new(0.01, 0.0, 0.0),
            gain_m3: 1.0,
            mean_score: 1.0,
        };
        assert_eq!(
            utility(UtilityKind::SOverD, &here, r),
            1.0 / EPSILON_M as f64
        );
    }
}
