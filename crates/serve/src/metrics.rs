//! Request counters and a latency histogram, written in Prometheus' text format.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Upper bounds of the latency histogram's buckets, seconds.
const BUCKETS: [f64; 14] = [
    0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0,
];

/// Per route: bucket counts (cumulative on output), sum of seconds, count.
type Histogram = ([u64; BUCKETS.len()], f64, u64);

/// The server's counters.
#[derive(Default)]
pub(crate) struct Metrics {
    /// `(route, status)` -> count.
    requests: Mutex<BTreeMap<(&'static str, u16), u64>>,
    /// Per route: bucket counts (cumulative on output), sum and count.
    latency: Mutex<BTreeMap<&'static str, Histogram>>,
    /// Requests refused because the queue was full.
    pub rejected: AtomicU64,
    /// Requests admitted and not yet answered.
    pub in_flight: AtomicU64,
    /// Requests the network answered, and the sum of the sizes of the batches they were in
    /// (their ratio is the mean batch size a request saw).
    pub network_requests: AtomicU64,
    pub batch_size_sum: AtomicU64,
}

/// The route label of a path (a fixed set, so that random paths cannot grow the table).
pub(crate) fn route(path: &str) -> &'static str {
    match path {
        "/" => "/",
        "/healthz" => "/healthz",
        "/metrics" => "/metrics",
        "/openapi.json" => "/openapi.json",
        "/v1/model" => "/v1/model",
        "/v1/detect" => "/v1/detect",
        "/v1/pose" => "/v1/pose",
        _ => "other",
    }
}

impl Metrics {
    pub fn record(&self, route: &'static str, status: u16, took: Duration) {
        *self
            .requests
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry((route, status))
            .or_default() += 1;
        let s = took.as_secs_f64();
        let mut l = self.latency.lock().unwrap_or_else(|e| e.into_inner());
        let e = l.entry(route).or_insert(([0; BUCKETS.len()], 0.0, 0));
        if let Some(i) = BUCKETS.iter().position(|b| s <= *b) {
            e.0[i] += 1;
        }
        e.1 += s;
        e.2 += 1;
    }

    pub fn render(&self) -> String {
        let mut o = String::new();
        o.push_str(
            "# HELP mtgrasp_http_requests_total HTTP requests answered, by route and status.\n",
        );
        o.push_str("# TYPE mtgrasp_http_requests_total counter\n");
        for ((r, s), n) in self
            .requests
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            let _ = writeln!(
                o,
                "mtgrasp_http_requests_total{{route=\"{r}\",status=\"{s}\"}} {n}"
            );
        }
        o.push_str("# HELP mtgrasp_http_request_duration_seconds Time from request to answer.\n");
        o.push_str("# TYPE mtgrasp_http_request_duration_seconds histogram\n");
        for (r, (b, sum, count)) in self
            .latency
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            let mut acc = 0;
            for (le, n) in BUCKETS.iter().zip(b) {
                acc += n;
                let _ = writeln!(
                    o,
                    "mtgrasp_http_request_duration_seconds_bucket{{route=\"{r}\",le=\"{le}\"}} {acc}"
                );
            }
            let _ = writeln!(
                o,
                "mtgrasp_http_request_duration_seconds_bucket{{route=\"{r}\",le=\"+Inf\"}} {count}"
            );
            let _ = writeln!(
                o,
                "mtgrasp_http_request_duration_seconds_sum{{route=\"{r}\"}} {sum}"
            );
            let _ = writeln!(
                o,
                "mtgrasp_http_request_duration_seconds_count{{route=\"{r}\"}} {count}"
            );
        }
        let gauge = |o: &mut String, name: &str, kind: &str, help: &str, v: u64| {
            let _ = writeln!(o, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {v}");
        };
        gauge(
            &mut o,
            "mtgrasp_queue_rejected_total",
            "counter",
            "Detection requests refused with 503 because the queue was full.",
            self.rejected.load(Ordering::Relaxed),
        );
        gauge(
            &mut o,
            "mtgrasp_inferences_in_flight",
            "gauge",
            "Detection requests admitted and not yet answered.",
            self.in_flight.load(Ordering::Relaxed),
        );
        gauge(
            &mut o,
            "mtgrasp_network_requests_total",
            "counter",
            "Detection requests the network answered.",
            self.network_requests.load(Ordering::Relaxed),
        );
        gauge(
            &mut o,
            "mtgrasp_batch_size_sum",
            "counter",
            "Sum over those requests of the size of the batch each was in.",
            self.batch_size_sum.load(Ordering::Relaxed),
        );
        o
    }
}
