//! The store on both backends: its bulk writes (multi-row inserts on SQLite, `COPY` on
//! PostgreSQL) read back bit for bit, and a cell's evaluations read back from one snapshot.
//!
//! The PostgreSQL half needs a server (PEGQ_TEST_POSTGRES, default the local one); without one
//! it prints that it was skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use common::PgTestDb;
use pegq::domain::params::EvaluateInput;
use pegq::domain::study::StudyInput;
use pegq::domain::JobSpec;
use pegq::engine::dynamics::Outcome;
use pegq::engine::evaluation::EpisodeRecord;
use pegq::engine::policy::Method;
use pegq::store::{Store, WorkerInfo};

/// Episodes whose final times are awkward doubles (subnormal, the largest, thirds), more of
/// them than one bulk statement takes. Not -0.0: SQLite keeps it as 0 (final times are never
/// negative anyway).
fn awkward_episodes(n: u64) -> Vec<EpisodeRecord> {
    let times = [5e-324, f64::MAX, 1.0 / 3.0, 0.0, 0.1, 2.2250738585072014e-308, 1e-7, 123_456_789.123_456_79];
    let methods = [Method::M1, Method::M2, Method::M3, Method::Seek];
    let outcomes = [Outcome::Captured, Outcome::Reached, Outcome::Timeout];
    (0..n)
        .map(|index| EpisodeRecord {
            index,
            method: methods[(index % 4) as usize],
            outcome: outcomes[(index % 3) as usize],
            stages: (index * 7919 % 100_000) as u32,
            final_time: {
                // Perturbed so that no two rows share a value, but the largest double is kept
                // itself (perturbed upwards it would be +inf, which is never stored).
                let time = times[(index % times.len() as u64) as usize];
                let perturbed = time * (1.0 + index as f64 * 1e-9);
                if perturbed.is_finite() {
                    perturbed
                } else {
                    time
                }
            },
            decision_ns: index * 1_000_003,
        })
        .collect()
}

async fn round_trip(store: &Store) {
    let input = EvaluateInput { methods: Some(vec![Method::M2]), episodes: Some(5000), ..Default::default() };
    let job = store.insert_job(&JobSpec::Evaluate(input.resolve(None, u64::MAX).unwrap())).await.unwrap();
    let info = WorkerInfo { name: "test".into(), host: "test".into(), pid: 1, threads: 1 };
    let worker = store.register_worker(&info).await.unwrap();
    let (_, lease) = store.claim_job(worker, 30.0).await.unwrap().expect("the queued job");
    let evaluation = store.evaluation_of_job(job.id).await.unwrap().unwrap().id;
    let written = awkward_episodes(2500);
    assert!(written.iter().all(|e| e.final_time.is_finite()));
    assert!(written.iter().filter(|e| e.final_time == f64::MAX).count() > 100, "the largest double is written");
    // One batch of many rows (bulk), then one of a few (a plain insert on PostgreSQL).
    store.store_episodes(&lease, &[(evaluation, &written[..2490])], 2490, None).await.unwrap();
    store.store_episodes(&lease, &[(evaluation, &written[2490..])], 2500, None).await.unwrap();
    let read = store.episodes_in_range(evaluation, 0, 10_000).await.unwrap();
    assert_eq!(read.len(), written.len());
    for (r, w) in read.iter().zip(&written) {
        assert_eq!(
            (r.index, r.method, r.outcome, r.stages, r.decision_ns),
            (w.index, w.method, w.outcome, w.stages, w.decision_ns)
        );
        assert_eq!(
            r.final_time.to_bits(),
            w.final_time.to_bits(),
            "episode {}: {} read as {}",
            w.index,
            w.final_time,
            r.final_time
        );
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn episodes_round_trip_bit_for_bit_on_sqlite() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&format!("sqlite://{}", dir.path().join("pegq.db").display()), None).await.unwrap();
    round_trip(&store).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn episodes_round_trip_bit_for_bit_on_postgres() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let store = Store::open(&pg.url, None).await.unwrap();
    round_trip(&store).await;
}

/// A study cell's evaluations, written a batch at a time (each batch of all of them in one
/// transaction, as a unit or a holder stores them) while another task reads them back as a
/// resuming holder does: every read sees all of them at the same episode. Read one by one,
/// a batch committed between two reads showed different counts and failed the study.
async fn cell_pages_share_a_snapshot(store: &Store) {
    let study = StudyInput::from_json(
        serde_json::json!({"episodes": 400, "methods": ["m2", "seek"], "vary": {"pursuers": [2, 3]}})
            .as_object()
            .unwrap()
            .clone(),
    )
    .unwrap()
    .resolve(&[], u64::MAX)
    .unwrap();
    let job = store.insert_job(&JobSpec::Study(study)).await.unwrap();
    let info = WorkerInfo { name: "test".into(), host: "test".into(), pid: 1, threads: 1 };
    let worker = store.register_worker(&info).await.unwrap();
    let (_, lease) = store.claim_job(worker, 30.0).await.unwrap().expect("the queued job");
    let study_id = store.study_of_job(job.id).await.unwrap().unwrap().id;
    let params = EvaluateInput { methods: Some(vec![Method::M2]), episodes: Some(400), ..Default::default() }
        .resolve(None, u64::MAX)
        .unwrap();
    let planned = [(None, params.clone()), (Some(0), params.clone()), (Some(1), params)];
    let ids: Vec<_> =
        store.cell_evaluations(&lease, study_id, 0, &planned).await.unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids.len(), 3);
    let episodes: Vec<EpisodeRecord> =
        awkward_episodes(400).into_iter().map(|e| EpisodeRecord { method: Method::M2, ..e }).collect();
    let writer = {
        let (store, lease, ids) = (store.clone(), lease.clone(), ids.clone());
        tokio::spawn(async move {
            for batch in episodes.chunks(5) {
                let pairs: Vec<_> = ids.iter().map(|&id| (id, batch)).collect();
                let done = (batch[0].index + 5) * ids.len() as u64;
                store.store_episodes(&lease, &pairs, done, None).await.unwrap();
            }
        })
    };
    let mut reads = 0;
    let mut seen = std::collections::BTreeSet::new();
    loop {
        let finished = writer.is_finished();
        let pages = store.cell_episodes_in_range(&ids, 0, 400).await.unwrap();
        let counts: Vec<usize> = pages.iter().map(Vec::len).collect();
        assert!(counts.iter().all(|&c| c == counts[0]), "read {reads}: the evaluations stored {counts:?}");
        assert!(pages.iter().all(|p| p.iter().enumerate().all(|(i, e)| e.index == i as u64)), "in index order");
        seen.insert(counts[0]);
        reads += 1;
        if finished {
            assert_eq!(counts[0], 400, "every batch is read back");
            break;
        }
    }
    writer.await.unwrap();
    assert!(seen.len() > 2, "the reads overlapped the writes: they saw {seen:?}");
    let none = store.cell_episodes_in_range(&[], 0, 400).await.unwrap();
    assert!(none.is_empty());
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cells_evaluations_read_back_from_one_snapshot_on_sqlite() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&format!("sqlite://{}", dir.path().join("pegq.db").display()), None).await.unwrap();
    cell_pages_share_a_snapshot(&store).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cells_evaluations_read_back_from_one_snapshot_on_postgres() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let store = Store::open(&pg.url, None).await.unwrap();
    cell_pages_share_a_snapshot(&store).await;
}
