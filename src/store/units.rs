//! Units: the parts of a job that idle workers can compute ahead of the worker holding it. A
//! long evaluation's episodes come in aligned shards; a study has one unit per M-1 training
//! run and shards of each cell's episodes. A helper claims a queued unit under a lease of its
//! own and stores the whole unit (its episodes or its trained weights, and its `done` mark)
//! in one transaction; the holder takes each unit in order as it reaches it: computes it if
//! it is still queued, uses what a helper stored, or computes a later free unit ahead while
//! a live helper has it.

use super::db::{args, DbRow, Tx};
use super::writes::{
    check_lease, check_unit_lease, count_unit_episodes, insert_episodes, lease_cleared, leased, mark_done, new_token,
    raise_progress, Lease,
};
use super::{Job, Store, StoreError};
use crate::domain::study::{M1Run, StudyParams};
use crate::domain::{EvaluationId, JobId};
use crate::domain::{UnitId, WorkerId};
use crate::engine::evaluation::{EpisodeRecord, BATCH_EPISODES};

/// The granularity of the shard size a store is configured with (and its default). A job's
/// last shards are smaller, whole batches of [`BATCH_EPISODES`] (see [`shards`]).
pub const UNIT_EPISODES: u64 = 8 * BATCH_EPISODES;

/// Episodes per shard of the jobs a store queues: a positive multiple of [`UNIT_EPISODES`],
/// at most [`UnitEpisodes::MAX`]. Larger shards mean fewer claims per second for the
/// database (see docs/scaling.md); smaller ones, finer sharing among few workers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnitEpisodes(u64);

impl UnitEpisodes {
    pub const DEFAULT: UnitEpisodes = UnitEpisodes(UNIT_EPISODES);
    /// 131,072 pages: about 1.07 billion episodes, beyond any one job.
    pub const MAX: u64 = UNIT_EPISODES * 131_072;

    pub fn new(episodes: u64) -> Result<UnitEpisodes, String> {
        if episodes == 0 || !episodes.is_multiple_of(UNIT_EPISODES) || episodes > Self::MAX {
            return Err(format!(
                "must be a positive multiple of {UNIT_EPISODES} episodes, at most {}, got {episodes}",
                Self::MAX
            ));
        }
        Ok(UnitEpisodes(episodes))
    }

    pub fn get(self) -> u64 {
        self.0
    }
}

impl Default for UnitEpisodes {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl std::str::FromStr for UnitEpisodes {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let episodes = s.trim().parse::<u64>().map_err(|_| format!("'{s}' is not a whole number of episodes"))?;
        UnitEpisodes::new(episodes)
    }
}

/// What part of its job a unit is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitPart {
    /// Episodes of an evaluation job.
    Episodes,
    /// A study's M-1 training run (its index in the study's runs), trained whole.
    Training(usize),
    /// Episodes of every evaluation of a study's cell (its index).
    Cell(usize),
}

impl UnitPart {
    fn kind(self) -> &'static str {
        match self {
            UnitPart::Episodes => "episodes",
            UnitPart::Training(_) => "training",
            UnitPart::Cell(_) => "cell",
        }
    }

    fn index(self) -> i64 {
        match self {
            UnitPart::Episodes => 0,
            UnitPart::Training(i) | UnitPart::Cell(i) => i as i64,
        }
    }
}

/// A unit of a job: episodes `start..stop` of its part (a training's episodes, for a
/// training run).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unit {
    pub id: UnitId,
    pub job: JobId,
    pub part: UnitPart,
    pub start: u64,
    pub stop: u64,
}

/// Where a unit stands, for the job's holder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitState {
    /// The job has no unit there (a short evaluation, or a job stored before it had units):
    /// the holder computes on.
    None,
    /// The holder took it (queued, or its helper's lease expired): compute it.
    Mine(Unit),
    /// A helper stored it: use what it stored.
    Done(Unit),
    /// A live helper computes it: compute something else meanwhile, or wait.
    Busy(Unit),
}

const UNIT_COLUMNS: &str = "id, job_id, kind, part, start, stop";

fn unit_from_row(row: &DbRow) -> Result<Unit, StoreError> {
    let id = UnitId(row.get("id")?);
    let index = row.count("part")? as usize;
    let part = match row.get::<String>("kind")?.as_str() {
        "episodes" => UnitPart::Episodes,
        "training" => UnitPart::Training(index),
        "cell" => UnitPart::Cell(index),
        other => return Err(StoreError::Corrupt(format!("unit {id} is of unknown kind {other:?}"))),
    };
    Ok(Unit { id, job: JobId(row.get("job_id")?), part, start: row.count("start")?, stop: row.count("stop")? })
}

/// Most units one job has: its units are inserted with it in one short transaction, so no
/// request can hold the database for long (a huge job gets larger shards instead).
pub const MAX_UNITS_PER_JOB: u64 = 4096;

/// The shard size of a job with `parts` parts of `episodes` episodes each (an evaluation, or a
/// study's cells) and `others` units besides: `size`, or the least multiple of it that keeps
/// the job within [`MAX_UNITS_PER_JOB`].
fn shard_size(episodes: u64, parts: u64, others: u64, size: UnitEpisodes) -> UnitEpisodes {
    let per_part = (MAX_UNITS_PER_JOB.saturating_sub(others) / parts.max(1)).max(1);
    let needed = episodes.div_ceil(per_part);
    let multiple = needed.div_ceil(size.get()).max(1);
    UnitEpisodes::new(multiple.saturating_mul(size.get()).min(UnitEpisodes::MAX)).unwrap_or(size)
}

/// Shards of `episodes` episodes in order: whole shards of `size` while at least two remain,
/// then shards of half what remains (whole batches, at least one), so that the last units of
/// a job finish close together whichever workers took them: with shards of one size, the
/// worker that takes the last one finishes up to a whole shard after the others, which then
/// wait (a few percent of a shared evaluation's time on two workers). `split_tail` false:
/// shards of `size` only, for a job at the unit limit.
fn shards(episodes: u64, size: UnitEpisodes, split_tail: bool) -> Vec<(u64, u64)> {
    let size = size.get();
    let mut shards = Vec::new();
    let mut start = 0;
    while start < episodes {
        let remaining = episodes - start;
        let shard = if !split_tail || remaining >= 2 * size {
            size
        } else {
            (remaining / 2 / BATCH_EPISODES * BATCH_EPISODES).clamp(BATCH_EPISODES, size)
        };
        let stop = (start + shard).min(episodes);
        shards.push((start, stop));
        start = stop;
    }
    shards
}

/// The shards of each of `parts` parts of `episodes` episodes, with split tails when the job
/// (with `others` units besides) stays within [`MAX_UNITS_PER_JOB`] that way.
fn part_shards(episodes: u64, parts: u64, others: u64, size: UnitEpisodes) -> Vec<(u64, u64)> {
    let split = shards(episodes, size, true);
    if others + parts * split.len() as u64 <= MAX_UNITS_PER_JOB {
        split
    } else {
        shards(episodes, size, false)
    }
}

/// The shards of a new evaluation job of `episodes` episodes (none when one shard would do).
pub(super) async fn create_evaluation_units(
    tx: &mut Tx,
    job: JobId,
    episodes: u64,
    size: UnitEpisodes,
) -> Result<(), StoreError> {
    if episodes <= size.get() {
        return Ok(());
    }
    let size = shard_size(episodes, 1, 0, size);
    let units: Vec<_> =
        part_shards(episodes, 1, 0, size).into_iter().map(|(start, stop)| (UnitPart::Episodes, start, stop)).collect();
    insert_units(tx, job, &units).await
}

/// The units of a new study: its training runs first (the cells need their weights), then
/// each cell's shards, so that unit ids follow the order the holder goes in.
pub(super) async fn create_study_units(
    tx: &mut Tx,
    job: JobId,
    study: &StudyParams,
    size: UnitEpisodes,
) -> Result<(), StoreError> {
    let mut units = Vec::new();
    for (run, m1) in study.m1_runs.iter().enumerate() {
        if let M1Run::Trained { params, .. } = m1 {
            units.push((UnitPart::Training(run), 0, params.episodes));
        }
    }
    let size = shard_size(study.episodes, study.cells as u64, units.len() as u64, size);
    let cell_shards = part_shards(study.episodes, study.cells as u64, units.len() as u64, size);
    for cell in 0..study.cells {
        units.extend(cell_shards.iter().map(|&(start, stop)| (UnitPart::Cell(cell), start, stop)));
    }
    insert_units(tx, job, &units).await
}

async fn insert_units(tx: &mut Tx, job: JobId, units: &[(UnitPart, u64, u64)]) -> Result<(), StoreError> {
    if units.is_empty() {
        return Ok(());
    }
    tx.insert_rows("units", &["job_id", "kind", "part", "start", "stop"], units, |&(part, start, stop)| {
        args![job.0, part.kind(), part.index(), start as i64, stop as i64]
    })
    .await
}

/// A condition on unit `u`: it can be computed now. A cell's shards need the weights of every
/// training run of their study, so they wait until those are done.
const UNIT_READY: &str = "(u.kind <> 'cell' OR NOT EXISTS (SELECT 1 FROM units t WHERE t.job_id = u.job_id \
                          AND t.kind = 'training' AND t.status <> 'done'))";

impl Store {
    /// For a worker with nothing else to do: the first queued (or abandoned) unit, ready to
    /// compute, of the oldest running job that has one, under a new lease of `lease_seconds`.
    pub async fn claim_unit(
        &self,
        worker: WorkerId,
        lease_seconds: f64,
    ) -> Result<Option<(Job, Unit, Lease)>, StoreError> {
        let d = self.db.dialect();
        let token = new_token();
        let sql = format!(
            "UPDATE units SET status = 'running', worker_id = $1, lease_token = $2, lease_expires_at = {expiry} \
             WHERE id = (SELECT u.id FROM units u JOIN jobs j ON j.id = u.job_id \
                         WHERE j.status = 'running' AND NOT j.cancel_requested AND {UNIT_READY} \
                           AND (u.status = 'queued' OR (u.status = 'running' AND u.lease_expires_at < {now} \
                                                        AND (u.worker_id IS NULL OR u.worker_id <> $1))) \
                         ORDER BY u.job_id, u.id LIMIT 1{skip}) \
             RETURNING {UNIT_COLUMNS}",
            expiry = (d.later)("$3"),
            now = d.now,
            skip = (d.skip_locked)("u"),
        );
        let mut tx = self.db.begin().await?;
        let claimed = tx.fetch_optional(&sql, args![worker.0, token.clone(), lease_seconds]).await?;
        tx.commit().await?;
        let Some(row) = claimed else { return Ok(None) };
        let unit = unit_from_row(&row)?;
        let job =
            self.job(unit.job).await?.ok_or_else(|| StoreError::Corrupt(format!("unit {} lost its job", unit.id)))?;
        Ok(Some((job, unit, Lease { job: unit.job, token, unit: Some(unit.id) })))
    }

    /// Store a whole shard (the episodes of each of its evaluations) and mark it done,
    /// atomically, if the lease still holds: a helper's lease on the unit, or the holder's on
    /// the job (for a unit it took ahead of its place). What was stored of the shard before
    /// (a stopped run's prefix) is replaced, by the same episodes: they depend only on the seed.
    pub async fn complete_unit(
        &self,
        lease: &Lease,
        unit: &Unit,
        evaluations: &[(EvaluationId, &[EpisodeRecord])],
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        replace_shard(&mut tx, unit, evaluations).await?;
        mark_done(&mut tx, unit.id, evaluations.len() as u64).await?;
        tx.commit().await
    }

    /// Store what a stopped run finished of a shard (`work` of it, in the job's measure),
    /// leaving the unit unfinished, in place of what was stored of it before. A cancelled
    /// job's helper may still store here: every episode computed before a cancel is kept.
    pub async fn store_unit_part(
        &self,
        lease: &Lease,
        unit: &Unit,
        evaluations: &[(EvaluationId, &[EpisodeRecord])],
        work: u64,
    ) -> Result<(), StoreError> {
        let mut tx = self.db.begin().await?;
        match lease.unit {
            Some(id) => check_unit_lease(&mut tx, lease, id, true).await?,
            None => check_lease(&mut tx, lease).await?,
        }
        replace_shard(&mut tx, unit, evaluations).await?;
        raise_progress(&mut tx, unit.id, work).await?;
        tx.commit().await
    }

    /// Whether helpers (workers other than the job's holder) still compute units of the job
    /// under a live lease: a cancelled job ends once they have stored what they finished.
    pub async fn helpers_busy(&self, lease: &Lease) -> Result<bool, StoreError> {
        let sql = format!(
            "SELECT COUNT(*) AS n FROM units WHERE job_id = $1 AND status = 'running' \
             AND lease_token <> $2 AND lease_expires_at > {}",
            self.db.dialect().now
        );
        let row = self.db.fetch_optional(&sql, args![lease.job.0, lease.token.clone()]).await?;
        Ok(row.map(|r| r.count("n")).transpose()?.unwrap_or(0) > 0)
    }

    /// The holder's view of its job's unit of `part` that holds `episode`, taking it when it
    /// is free.
    pub async fn holder_unit(&self, lease: &Lease, part: UnitPart, episode: u64) -> Result<UnitState, StoreError> {
        let d = self.db.dialect();
        let mut tx = leased(&self.db, lease).await?;
        let sql = format!(
            "SELECT {UNIT_COLUMNS}, status, lease_token, \
                    CAST(CASE WHEN lease_expires_at < {} THEN 1 ELSE 0 END AS BIGINT) AS expired \
             FROM units WHERE job_id = $1 AND kind = $2 AND part = $3 AND start <= $4 AND $4 < stop",
            d.now
        );
        let found = tx.fetch_optional(&sql, args![lease.job.0, part.kind(), part.index(), episode as i64]).await?;
        let Some(row) = found else {
            tx.commit().await?;
            return Ok(UnitState::None);
        };
        let unit = unit_from_row(&row)?;
        let status: String = row.get("status")?;
        let token: Option<String> = row.get("lease_token")?;
        let expired = row.get::<i64>("expired")? == 1;
        let state = match status.as_str() {
            "done" => UnitState::Done(unit),
            "running" if token.as_deref() != Some(&lease.token) && !expired => UnitState::Busy(unit),
            _ => {
                // Held under the job's own token: the heartbeat that keeps the job keeps it.
                let sql = format!("UPDATE units SET {HELD_BY_JOB} WHERE id = $3 AND status <> 'done'");
                tx.execute(&sql, args![lease.job.0, lease.token.clone(), unit.id]).await?;
                UnitState::Mine(unit)
            }
        };
        tx.commit().await?;
        Ok(state)
    }

    /// For a holder that would wait on a helper's unit `busy`: take the first free unit of its
    /// job after that one, ready to compute, to compute ahead (under the job's lease).
    pub async fn holder_take_ahead(&self, lease: &Lease, busy: &Unit) -> Result<Option<Unit>, StoreError> {
        let d = self.db.dialect();
        let mut tx = leased(&self.db, lease).await?;
        let sql = format!(
            "UPDATE units SET {HELD_BY_JOB} \
             WHERE id = (SELECT u.id FROM units u WHERE u.job_id = $1 AND u.id > $3 AND {UNIT_READY} \
                           AND (u.status IN ('queued', 'holder') OR (u.status = 'running' AND u.lease_expires_at < {now})) \
                         ORDER BY u.id LIMIT 1{skip}) \
             RETURNING {UNIT_COLUMNS}",
            now = d.now,
            skip = (d.skip_locked)("u"),
        );
        let row = tx.fetch_optional(&sql, args![lease.job.0, lease.token.clone(), busy.id]).await?;
        tx.commit().await?;
        row.as_ref().map(unit_from_row).transpose()
    }

    /// Leave a unit a helper failed on to the job's holder (helpers do not take it again).
    pub async fn leave_to_holder(&self, lease: &Lease) -> Result<(), StoreError> {
        let unit = lease.unit.ok_or_else(|| StoreError::Corrupt("a job lease is not a unit's".into()))?;
        let sql = format!(
            "UPDATE units SET status = 'holder', worker_id = NULL, {} WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            lease_cleared()
        );
        self.db.execute(&sql, args![unit, lease.token.clone()]).await?;
        Ok(())
    }

    /// The holder finished computing a unit of its own (whose results it stored as it went,
    /// for each of `per_episode` evaluations).
    pub async fn finish_holder_unit(&self, lease: &Lease, unit: &Unit, per_episode: u64) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        mark_done(&mut tx, unit.id, per_episode).await?;
        tx.commit().await
    }
}

/// Replace whatever is stored of a shard's episodes by `evaluations`' records, counting them
/// to the worker whose lease the unit is under.
async fn replace_shard(
    tx: &mut Tx,
    unit: &Unit,
    evaluations: &[(EvaluationId, &[EpisodeRecord])],
) -> Result<(), StoreError> {
    let mut stored = 0;
    for &(evaluation, records) in evaluations {
        let sql = "DELETE FROM episodes WHERE evaluation_id = $1 AND idx >= $2 AND idx < $3";
        tx.execute(sql, args![evaluation.0, unit.start as i64, unit.stop as i64]).await?;
        insert_episodes(tx, evaluation, records).await?;
        stored += records.len();
    }
    count_unit_episodes(tx, unit.id, stored).await
}

/// Assignments that put a unit under the lease of its job's holder (`$1` the job, `$2` its
/// token): the heartbeat that keeps the job keeps the unit.
const HELD_BY_JOB: &str = "status = 'running', worker_id = (SELECT worker_id FROM jobs WHERE id = $1), \
                           lease_token = $2, lease_expires_at = (SELECT lease_expires_at FROM jobs WHERE id = $1)";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_sizes_are_whole_pages() {
        assert_eq!("16384".parse::<UnitEpisodes>().unwrap().get(), 16384);
        for bad in ["0", "1000", "8193", "-8192", "lots", &(UnitEpisodes::MAX + UNIT_EPISODES).to_string()] {
            let error = bad.parse::<UnitEpisodes>().unwrap_err();
            assert!(error.contains(bad) || error.contains("multiple"), "{bad}: {error}");
        }
    }

    #[test]
    fn a_job_has_at_most_its_units_in_shards_of_whole_pages() {
        let size = UnitEpisodes::DEFAULT;
        assert_eq!(shard_size(100_000, 1, 0, size), size, "a job within the bound keeps the server's size");
        for (episodes, parts, others) in [(10_000_000, 1000, 200), (1 << 40, 1, 0), (8192 * 4096 + 1, 1, 0)] {
            let shard = shard_size(episodes, parts, others, size);
            assert_eq!(shard.get() % UNIT_EPISODES, 0);
            let units = parts * part_shards(episodes.min(1 << 32), parts, others, shard).len() as u64 + others;
            assert!(units <= MAX_UNITS_PER_JOB || shard.get() == UnitEpisodes::MAX, "{episodes} x {parts}: {units}");
        }
    }

    #[test]
    fn shards_cover_the_episodes_once_in_order() {
        let size = UnitEpisodes::new(2 * UNIT_EPISODES).unwrap();
        let whole = shards(5 * UNIT_EPISODES + 7, size, false);
        assert_eq!(whole.len(), 3);
        assert_eq!(whole[0], (0, 2 * UNIT_EPISODES));
        assert!(whole.windows(2).all(|w| w[0].1 == w[1].0));
        assert_eq!(whole[2].1, 5 * UNIT_EPISODES + 7);
        for episodes in [1, 1023, 1024, 8192, 10_000, 16_384, 16_385, 60_000, 80_000, 1_000_000] {
            for size in [UnitEpisodes::DEFAULT, size] {
                let split = shards(episodes, size, true);
                assert_eq!(split[0].0, 0);
                assert!(split.windows(2).all(|w| w[0].1 == w[1].0), "{episodes}: {split:?}");
                assert_eq!(split.last().unwrap().1, episodes);
                // Whole batches (but the last), never larger than the size, never growing.
                assert!(split[..split.len() - 1].iter().all(|(a, b)| (b - a) % BATCH_EPISODES == 0));
                assert!(split.iter().all(|(a, b)| b - a <= size.get()));
                assert!(split.windows(2).all(|w| w[1].1 - w[1].0 <= w[0].1 - w[0].0), "{episodes}: {split:?}");
                // At most a few more than whole shards: the tail halves down to one batch.
                assert!(split.len() <= episodes.div_ceil(size.get()) as usize + 5, "{episodes}: {split:?}");
            }
        }
        let tail = shards(80_000, UnitEpisodes::DEFAULT, true);
        assert_eq!(tail[..8], shards(65_536, UnitEpisodes::DEFAULT, false)[..]);
        assert_eq!(tail.last().unwrap().1 - tail.last().unwrap().0, 128, "{tail:?}");
    }

    #[test]
    fn a_job_at_the_unit_limit_keeps_whole_shards() {
        let size = UnitEpisodes::DEFAULT;
        let parts = MAX_UNITS_PER_JOB / 10;
        let whole = shards(10 * size.get(), size, false);
        assert_eq!(part_shards(10 * size.get(), parts, 0, size), whole);
        assert!(part_shards(10 * size.get(), 1, 0, size).len() > whole.len());
    }
}
