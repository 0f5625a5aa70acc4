//! Where the time of an engine call went.

use std::time::{Duration, Instant};

/// Time spent per stage of one call. Stages that did not run stay zero.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// YOLO: letterbox, network, decoding and NMS.
    pub detect: Duration,
    /// VAE decoder calls.
    pub decode: Duration,
    /// VAE encoder calls.
    pub encode: Duration,
    /// ZNCC: frame contexts, score maps, peaks.
    pub matching: Duration,
    /// The whole call, including what the stages above leave out (CEM bookkeeping, crops).
    pub total: Duration,
}

impl Timings {
    /// Runs `f` and adds its duration to the stage that `stage` selects.
    pub(crate) fn time<T>(&mut self, stage: fn(&mut Timings) -> &mut Duration, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        *stage(self) += start.elapsed();
        out
    }

    /// Adds `other`'s stages (not its total) to these.
    pub(crate) fn add(&mut self, other: &Timings) {
        self.detect += other.detect;
        self.decode += other.decode;
        self.encode += other.encode;
        self.matching += other.matching;
    }
}

/// Selects [`Timings::detect`].
pub(crate) fn detect(t: &mut Timings) -> &mut Duration {
    &mut t.detect
}

/// Selects [`Timings::decode`].
pub(crate) fn decode(t: &mut Timings) -> &mut Duration {
    &mut t.decode
}

/// Selects [`Timings::encode`].
pub(crate) fn encode(t: &mut Timings) -> &mut Duration {
    &mut t.encode
}

/// Selects [`Timings::matching`].
pub(crate) fn matching(t: &mut Timings) -> &mut Duration {
    &mut t.matching
}
