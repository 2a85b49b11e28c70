//! The counters a process exports at `/metrics`: the job runner counts the episodes it
//! simulates and stores, the server the requests it answers.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

#[derive(Debug, Default)]
pub struct Metrics {
    episodes_simulated: AtomicU64,
    http_requests: Mutex<BTreeMap<(String, u16), u64>>,
}

impl Metrics {
    /// Count episodes simulated and stored (one per method).
    pub fn count_episodes(&self, episodes: u64) {
        self.episodes_simulated.fetch_add(episodes, Ordering::Relaxed);
    }

    pub fn episodes_simulated(&self) -> u64 {
        self.episodes_simulated.load(Ordering::Relaxed)
    }

    pub fn count_request(&self, method: &str, status: u16) {
        let mut map = self.http_requests.lock().expect("metrics lock");
        *map.entry((method.to_string(), status)).or_default() += 1;
    }

    /// Requests answered so far, by (method, status).
    pub fn requests(&self) -> BTreeMap<(String, u16), u64> {
        self.http_requests.lock().expect("metrics lock").clone()
    }
}
