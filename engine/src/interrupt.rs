//! Stopping long computations from inside: a job's stop flag, seen by the stage loop of an
//! episode and by the interior-point solver between its iterations, so that a cancel takes
//! effect within a stage's iteration even when one stage game takes seconds (M-2 with a
//! thousand pursuers solves a 1000 x 1001 linear program per stage).
//!
//! The flag is scoped to the calling thread for the duration of [`unless_stopped`] (it is not
//! threaded through every policy and solver signature, which never need it otherwise). A
//! result computed while the flag was set is meaningless, and `unless_stopped` drops it: so an
//! interrupt never changes a result that is kept, and determinism holds.

use std::sync::atomic::{AtomicBool, Ordering};

scoped_tls::scoped_thread_local!(static STOP: AtomicBool);

/// Run `work` on this thread with `stop` watched inside it; None if `stop` was set by the
/// time it returned (its result may have been cut short).
pub fn unless_stopped<R>(stop: &AtomicBool, work: impl FnOnce() -> R) -> Option<R> {
    let result = STOP.set(stop, work);
    (!stop.load(Ordering::Relaxed)).then_some(result)
}

/// Run `work` on this thread with `stop` watched inside it, keeping its result whatever the
/// flag says: for work that leaves itself whole when it sees the stop (a training rolls an
/// interrupted episode back).
pub fn watched<R>(stop: &AtomicBool, work: impl FnOnce() -> R) -> R {
    STOP.set(stop, work)
}

/// Whether the computation running on this thread should stop now (false outside
/// [`unless_stopped`]).
pub fn requested() -> bool {
    STOP.is_set() && STOP.with(|stop| stop.load(Ordering::Relaxed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flag_is_seen_only_inside_its_scope() {
        let stop = AtomicBool::new(false);
        assert!(!requested());
        assert_eq!(unless_stopped(&stop, requested), Some(false));
        let result = unless_stopped(&stop, || {
            stop.store(true, Ordering::Relaxed);
            requested()
        });
        assert_eq!(result, None, "a result computed after the stop is dropped");
        assert!(!requested(), "outside the scope nothing is requested");
    }
}
