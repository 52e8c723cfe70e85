//! Test rig of the service: the backend on a simulator whose device time runs only when a test lets
//! it, and waits for states of the stream instead of wall-clock time.

use std::time::{Duration, Instant};

use super::{Backend, Connection, Source, Status};
use crate::device::sim::{Pacing, ScenarioKind, SimClock, SimConfig};

/// The service on a simulator whose device time runs only when the test lets it: tests wait for
/// states of the stream, not for wall-clock time, so a loaded machine cannot make them flaky.
pub(super) struct Rig {
    pub(super) backend: Backend,
    pub(super) clock: SimClock,
}

impl std::ops::Deref for Rig {
    type Target = Backend;
    fn deref(&self) -> &Backend {
        &self.backend
    }
}

impl Rig {
    pub(super) fn start() -> Rig {
        let clock = SimClock::new();
        let backend = Backend::start_with(Some(sim()), Pacing::Stepped(clock.clone()));
        Rig { backend, clock }
    }

    /// Lets device time run `ms` further, at about the pace of the wall clock (for what the
    /// service does on wall-clock periods, such as publishing the status every 100 ms).
    pub(super) fn run_ms(&self, ms: u64) {
        for _ in 0..ms / 10 {
            self.clock.advance_ms(10);
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Advances device time (10 ms per 1 ms) until the status satisfies `ok`.
pub(super) fn wait_for(rig: &Rig, what: &str, ok: impl Fn(&Status) -> bool) -> Status {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = rig.status();
        if ok(&s) {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {s:?}"
        );
        rig.clock.advance_ms(10);
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A service streaming from the simulator.
pub(super) fn streaming_sim() -> Rig {
    let rig = Rig::start();
    wait_for(&rig, "streaming", |s| s.connection == Connection::Streaming);
    rig
}

pub(super) fn sim() -> Source {
    Source::Sim(SimConfig {
        scenario: ScenarioKind::Fist,
        ..SimConfig::default()
    })
}
