//! `/metrics`: the request counters the middleware keeps, and the Prometheus text exposition of them
//! with the service's counters (jobs by state, queue depth, images rendered, render seconds).

use crate::service::store::JobState;
use crate::service::ServiceMetrics;
use std::sync::atomic::{AtomicU64, Ordering};

/// Latency histogram buckets (seconds) of `/metrics`.
const BUCKETS: [f64; 8] = [0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1.0, 5.0];

/// Request counters for `/metrics`.
#[derive(Default)]
pub struct HttpMetrics {
    requests: AtomicU64,
    buckets: [AtomicU64; 8],
    sum_micros: AtomicU64,
}

impl HttpMetrics {
    /// Counts one request that took `secs`.
    pub(super) fn record(&self, secs: f64) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        self.sum_micros
            .fetch_add((secs * 1e6) as u64, Ordering::Relaxed);
        for (b, le) in self.buckets.iter().zip(BUCKETS) {
            if secs <= le {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// The text exposition format (version 0.0.4) of the service's counters `m` and the request counters.
pub(super) fn exposition(m: ServiceMetrics, http: &HttpMetrics) -> String {
    let (counts, images, seconds) = (m.jobs_by_state, m.images_rendered, m.render_seconds);
    let mut s = String::new();
    s.push_str("# HELP vapo_jobs Jobs by state.\n# TYPE vapo_jobs gauge\n");
    for (st, n) in &counts {
        s.push_str(&format!("vapo_jobs{{state=\"{}\"}} {n}\n", st.name()));
    }
    let queued = counts
        .iter()
        .find(|(st, _)| *st == JobState::Queued)
        .map_or(0, |c| c.1);
    s.push_str("# HELP vapo_queue_depth Jobs waiting to run.\n# TYPE vapo_queue_depth gauge\n");
    s.push_str(&format!("vapo_queue_depth {queued}\n"));
    s.push_str("# HELP vapo_images_rendered_total Images in complete shards.\n# TYPE vapo_images_rendered_total counter\n");
    s.push_str(&format!("vapo_images_rendered_total {images}\n"));
    s.push_str("# HELP vapo_render_seconds_total Seconds spent rendering finished jobs.\n# TYPE vapo_render_seconds_total counter\n");
    s.push_str(&format!("vapo_render_seconds_total {seconds}\n"));
    s.push_str("# HELP vapo_http_request_duration_seconds HTTP request latency.\n# TYPE vapo_http_request_duration_seconds histogram\n");
    for (b, le) in http.buckets.iter().zip(BUCKETS) {
        s.push_str(&format!(
            "vapo_http_request_duration_seconds_bucket{{le=\"{le}\"}} {}\n",
            b.load(Ordering::Relaxed)
        ));
    }
    let total = http.requests.load(Ordering::Relaxed);
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {total}\n"
    ));
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_sum {}\n",
        http.sum_micros.load(Ordering::Relaxed) as f64 / 1e6
    ));
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_count {total}\n"
    ));
    s
}
