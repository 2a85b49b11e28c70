//! The replay memory of this process's trainings, bounded by `--max-replay-mib`: a training
//! with experience replay reserves its full buffer before it fills it and gives it back when it
//! ends, waiting while others hold it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::{Inner, JobError, MIB};

/// How often a training waiting for replay memory looks again (and at its stop flag).
const MEMORY_POLL: Duration = Duration::from_millis(50);

/// The semaphore's permits for `bytes` of memory, one a MiB.
pub(super) fn replay_permits(bytes: u64) -> u32 {
    bytes.div_ceil(MIB).min(u64::from(u32::MAX)) as u32
}

/// Replay memory held by a training, or the stop that came while it waited.
#[derive(Debug)]
pub(super) enum Reservation {
    /// Held until dropped (None for a training without replay).
    Held(#[allow(dead_code)] Option<OwnedSemaphorePermit>),
    Stopped,
}

/// Take `bytes` from `memory` (of `total` permits), waiting while others hold it.
async fn reserve(memory: &Arc<Semaphore>, total: u32, bytes: u64, stop: &AtomicBool) -> Result<Reservation, String> {
    if bytes == 0 {
        return Ok(Reservation::Held(None));
    }
    let needed = replay_permits(bytes);
    if needed > total {
        // Another process accepted it (a server with a larger bound): this one never can.
        return Err(format!(
            "its replay buffer takes {needed} MiB, more than this worker's --max-replay-mib of {total}"
        ));
    }
    loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(Reservation::Stopped);
        }
        if let Ok(permit) = memory.clone().try_acquire_many_owned(needed) {
            return Ok(Reservation::Held(Some(permit)));
        }
        tokio::time::sleep(MEMORY_POLL).await;
    }
}

impl Inner {
    /// Reserve `bytes` of replay memory, waiting while other trainings hold it.
    pub(super) async fn reserve_replay(&self, bytes: u64, stop: &AtomicBool) -> Result<Reservation, JobError> {
        let total = replay_permits(self.config.max_replay_bytes);
        reserve(&self.replay_memory, total, bytes, stop).await.map_err(JobError::Params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn a_training_waits_while_others_hold_the_memory() {
        let memory = Arc::new(Semaphore::new(3));
        let (stop, never) = (AtomicBool::new(false), AtomicBool::new(false));
        let first = reserve(&memory, 3, 2 * MIB + 1, &never).await.unwrap();
        assert!(matches!(first, Reservation::Held(Some(_))), "3 MiB of 3");
        assert_eq!(memory.available_permits(), 0);
        // A second waits, for as long as the first holds it...
        let second = reserve(&memory, 3, MIB, &never);
        tokio::pin!(second);
        assert!(tokio::time::timeout(Duration::from_secs(60), &mut second).await.is_err(), "it waited");
        drop(first);
        assert!(matches!(second.await.unwrap(), Reservation::Held(Some(_))));
        // ...and a stop ends the wait.
        let _held = reserve(&memory, 3, 2 * MIB, &never).await.unwrap();
        let waiting = reserve(&memory, 3, 2 * MIB, &stop);
        tokio::pin!(waiting);
        assert!(tokio::time::timeout(Duration::from_secs(1), &mut waiting).await.is_err());
        stop.store(true, Ordering::Relaxed);
        assert!(matches!(waiting.await.unwrap(), Reservation::Stopped));
        // A buffer larger than all of it is refused naming the flag; none needs nothing.
        assert!(reserve(&memory, 3, 4 * MIB, &never).await.unwrap_err().contains("--max-replay-mib of 3"));
        assert!(matches!(reserve(&memory, 3, 0, &never).await.unwrap(), Reservation::Held(None)));
    }
}
