//! What a stopped run keeps of the episodes it finished: the one rule for the holder's batch
//! and for a unit's (a cancelled job keeps every finished episode, an interrupted one the
//! prefix its evaluations share), and the counts of records it stores.

use crate::engine::evaluation::EpisodeRecord;

/// What an interrupted run keeps of the records (per evaluation) it finished from `first`
/// on: the episodes every evaluation has from `first` without a gap, which a resumed run
/// continues from. Returns them and the first episode not kept.
pub(super) fn shared_prefix(records: Vec<Vec<EpisodeRecord>>, first: u64) -> (Vec<Vec<EpisodeRecord>>, u64) {
    let prefix = records.iter().map(|r| contiguous_from(r, first)).min().unwrap_or(first);
    let kept = records.into_iter().map(|r| r.into_iter().filter(|e| e.index < prefix).collect()).collect();
    (kept, prefix)
}

/// The first index from `start` on that `records` (ordered by index) lacks.
fn contiguous_from(records: &[EpisodeRecord], start: u64) -> u64 {
    let mut next = start;
    for r in records {
        if r.index == next {
            next += 1;
        } else if r.index > next {
            break;
        }
    }
    next
}

/// How many episodes `records` (one evaluation's, ordered by index) hold.
pub(super) fn finished_episodes(records: &[EpisodeRecord]) -> u64 {
    let mut count = 0;
    let mut last = None;
    for r in records {
        if last != Some(r.index) {
            count += 1;
            last = Some(r.index);
        }
    }
    count
}

/// Methods per episode in one evaluation's records of a batch (at least 1).
pub(super) fn methods_in(records: &[EpisodeRecord]) -> u64 {
    let Some(first) = records.first() else { return 1 };
    records.iter().take_while(|r| r.index == first.index).count() as u64
}
