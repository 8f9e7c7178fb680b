//! Per-stage timing of an episode. The episode loop owns the clock; a policy
//! only marks where its stages end ([`StageClock::lap`]), so every policy's
//! time is split the same way and nothing else of the loop is in its reach.

use std::time::Instant;

/// Seconds spent per stage of an episode.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    pub render: f64,
    pub integrate: f64,
    pub anomaly: f64,
    pub views: f64,
    pub gain: f64,
    pub planning: f64,
    pub metrics: f64,
}

/// A stage of the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Render,
    Integrate,
    Anomaly,
    Views,
    Gain,
    Planning,
    Metrics,
}

impl StageTimes {
    fn slot(&mut self, stage: Stage) -> &mut f64 {
        match stage {
            Stage::Render => &mut self.render,
            Stage::Integrate => &mut self.integrate,
            Stage::Anomaly => &mut self.anomaly,
            Stage::Views => &mut self.views,
            Stage::Gain => &mut self.gain,
            Stage::Planning => &mut self.planning,
            Stage::Metrics => &mut self.metrics,
        }
    }
}

/// Accumulates the time between laps into stages.
#[derive(Clone, Debug)]
pub struct StageClock {
    times: StageTimes,
    last: Instant,
}

impl Default for StageClock {
    fn default() -> Self {
        Self {
            times: StageTimes::default(),
            last: Instant::now(),
        }
    }
}

impl StageClock {
    /// Starts a lap now without charging the time since the last one.
    pub fn restart(&mut self) {
        self.last = Instant::now();
    }

    /// Charges the time since the last lap (or restart) to `stage`.
    pub fn lap(&mut self, stage: Stage) {
        let now = Instant::now();
        *self.times.slot(stage) += (now - self.last).as_secs_f64();
        self.last = now;
    }

    /// Runs `f`, charging its time to `stage`.
    pub fn time<T>(&mut self, stage: Stage, f: impl FnOnce() -> T) -> T {
        self.restart();
        let out = f();
        self.lap(stage);
        out
    }

    pub fn times(&self) -> StageTimes {
        self.times
    }
}
