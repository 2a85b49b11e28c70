//! The requests a server has answered, by method and status, for `/metrics` (the job runner
//! counts the episodes it simulates itself).

use std::collections::BTreeMap;
use std::sync::Mutex;

/// Counters that only go up.
#[derive(Debug, Default)]
pub struct RequestCounts(Mutex<BTreeMap<(String, u16), u64>>);

impl RequestCounts {
    pub fn count(&self, method: &str, status: u16) {
        let mut map = self.0.lock().expect("request counts lock");
        *map.entry((method.to_string(), status)).or_default() += 1;
    }

    /// Requests answered so far, by (method, status).
    pub fn snapshot(&self) -> BTreeMap<(String, u16), u64> {
        self.0.lock().expect("request counts lock").clone()
    }
}
