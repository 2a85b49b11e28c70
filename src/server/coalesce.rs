//! Coalesced reads: concurrent requests for the same resource share one database read and one
//! serialization. A request is answered only by a read that started after it arrived, so no
//! answer is older than its request (a client that cancels a job and then reads it sees the
//! cancel); it waits for at most the read in progress and the one after it.

use std::collections::HashMap;
use std::future::Future;
use std::hash::Hash;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use axum::body::Bytes;

/// Reads of resources keyed by `K` whose answers are JSON bodies.
pub struct CoalescedReads<K> {
    /// One clock for arrivals and read starts: a read serves the requests that arrived before
    /// it started.
    ticket: AtomicU64,
    slots: Mutex<HashMap<K, Arc<Slot>>>,
}

#[derive(Default)]
struct Slot {
    /// The latest successful read: when it started, and its body. Requests for the key queue
    /// on this (tokio's mutex is fair), one reads, and those behind it take its body.
    latest: tokio::sync::Mutex<Option<(u64, Bytes)>>,
}

impl<K: Hash + Eq + Copy> Default for CoalescedReads<K> {
    fn default() -> Self {
        CoalescedReads { ticket: AtomicU64::new(0), slots: Mutex::new(HashMap::new()) }
    }
}

impl<K: Hash + Eq + Copy> CoalescedReads<K> {
    /// The body for `key`: from a read of `read` that started after this call, its own or a
    /// concurrent request's. Errors are not shared: each request that meets one reads again.
    pub async fn read<E, Fut>(&self, key: K, read: impl FnOnce() -> Fut) -> Result<Bytes, E>
    where
        Fut: Future<Output = Result<Bytes, E>>,
    {
        let arrived = self.ticket.fetch_add(1, Ordering::SeqCst);
        let slot = self.slots.lock().expect("slots lock").entry(key).or_default().clone();
        let result = {
            let mut latest = slot.latest.lock().await;
            match &*latest {
                Some((started, body)) if *started > arrived => Ok(body.clone()),
                _ => {
                    let started = self.ticket.fetch_add(1, Ordering::SeqCst);
                    let result = read().await;
                    if let Ok(body) = &result {
                        *latest = Some((started, body.clone()));
                    }
                    result
                }
            }
        };
        let mut slots = self.slots.lock().expect("slots lock");
        // Forget a key nobody else is reading (the map's reference and this one are all).
        if Arc::strong_count(&slot) == 2 {
            slots.remove(&key);
        }
        result
    }

    /// Keys with a read in progress or waiting (idle keys are forgotten).
    #[cfg(test)]
    fn keys_held(&self) -> usize {
        self.slots.lock().expect("slots lock").len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_reads_share_one_read_and_none_is_older_than_its_request() {
        let reads = Arc::new(CoalescedReads::<u32>::default());
        let version = Arc::new(AtomicUsize::new(0));
        let performed = Arc::new(AtomicUsize::new(0));
        let mut tasks = Vec::new();
        for _ in 0..64 {
            let (reads, version, performed) = (reads.clone(), version.clone(), performed.clone());
            tasks.push(tokio::spawn(async move {
                // What the resource was when the request arrived: its answer must be at least it.
                let seen = version.load(Ordering::SeqCst);
                let body = reads
                    .read(7, || async {
                        performed.fetch_add(1, Ordering::SeqCst);
                        let now = version.fetch_add(1, Ordering::SeqCst) + 1;
                        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                        Ok::<_, ()>(Bytes::from(now.to_string()))
                    })
                    .await
                    .unwrap();
                let answered: usize = std::str::from_utf8(&body).unwrap().parse().unwrap();
                assert!(answered > seen, "answered with version {answered}, older than {seen} seen at arrival");
            }));
        }
        for task in tasks {
            task.await.unwrap();
        }
        let performed = performed.load(Ordering::SeqCst);
        assert!(performed < 64, "64 concurrent requests made {performed} reads");
        assert_eq!(reads.keys_held(), 0);
    }

    #[tokio::test]
    async fn errors_are_not_shared() {
        let reads = CoalescedReads::<u32>::default();
        assert_eq!(reads.read(1, || async { Err::<Bytes, _>("down") }).await, Err("down"));
        assert_eq!(reads.read(1, || async { Ok::<_, &str>(Bytes::from("up")) }).await, Ok(Bytes::from("up")));
    }
}
