//! The seven handlers that read the job store, the reports or a job's files do it off the async threads:
//! with the store's and the reports' locks held on another thread, a server on a one-thread runtime
//! still answers `/healthz` at once while each of those requests waits for the locks.

use crate::server::{router, AppState};
use crate::service::{Service, ServiceConfig};
use crate::util::read_limits::ReadLimits;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// How long the locks are held per request.
const HOLD: Duration = Duration::from_millis(1200);

/// Each request, and its status once the locks are free (no such job or report in an empty store).
const WAITING: [(&str, u16); 7] = [
    ("/v1/jobs/j0", 404),                   // get_job
    ("/v1/jobs", 200),                      // list_jobs
    ("/v1/jobs/j0/shards", 404),            // list_shards
    ("/v1/reports/r0123456789abcdef", 404), // get_report
    ("/v1/jobs/j0/shards/0", 404),          // download_shard
    ("/v1/jobs/j0/files/job.json", 404),    // download_job_file
    ("/metrics", 200),                      // metrics
];

/// Sends `GET path` on a new connection without reading the answer.
fn send_get(addr: &str, path: &str) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    s
}

/// The status of the answer on `s`, read to its end.
fn status_of(mut s: TcpStream) -> u16 {
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let mut text = Vec::new();
    s.read_to_end(&mut text).unwrap();
    let text = String::from_utf8_lossy(&text);
    text.split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("{text}"))
}

/// Serves `service` (no tokens, no worker) on a current-thread runtime of its own thread.
fn serve_on_one_thread(service: Arc<Service>) -> String {
    let state = AppState {
        service,
        tokens: Arc::new(vec![]),
        metrics: Default::default(),
        openapi: axum::body::Bytes::from_static(b"{}"),
    };
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.set_nonblocking(true).unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let app = router(state, 1 << 16, 1 << 16);
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener).unwrap();
            axum::serve(listener, app).await
        })
    });
    addr
}

#[test]
fn requests_waiting_for_the_store_leave_the_runtime_thread_free() {
    let tmp = tempfile::tempdir().unwrap();
    let service = Service::open(ServiceConfig {
        data: tmp.path().join("data"),
        model_roots: vec![],
        max_images: 10,
        max_pixels: 1 << 20,
        max_path_work: u64::MAX,
        limits: ReadLimits::DEFAULT,
        min_free_bytes: 0,
        max_concurrent_uploads: 1,
        max_concurrent_reports: 1,
    })
    .unwrap();
    let addr = serve_on_one_thread(service.clone());
    assert_eq!(
        status_of(send_get(&addr, "/healthz")),
        503,
        "no worker runs"
    );
    for (path, want) in WAITING {
        let (locked, is_locked) = mpsc::channel();
        let holder = {
            let service = service.clone();
            std::thread::spawn(move || service.hold_locks_for(HOLD, locked))
        };
        is_locked.recv().unwrap();
        let t0 = Instant::now();
        let waiting = send_get(&addr, path);
        // Time for the server to read the request and call its handler, which now waits for a lock.
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(status_of(send_get(&addr, "/healthz")), 503);
        let healthz = t0.elapsed();
        let status = status_of(waiting);
        let waited = t0.elapsed();
        holder.join().unwrap();
        assert!(
            healthz < HOLD / 2,
            "GET {path} blocked the runtime's one thread: /healthz took {healthz:?} while it waited"
        );
        assert_eq!(status, want, "GET {path}");
        assert!(
            waited >= HOLD * 3 / 4,
            "GET {path} answered after {waited:?}: it did not wait for the locks, so this proves nothing"
        );
    }
}
