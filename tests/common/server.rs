//! Starting the real `serve` binary on loopback for the server tests, and the calls they share.

use super::bin;
use super::http::{request, HttpResponse};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

pub const TOKEN: &str = "test-token-123";

/// A `serve` child process on loopback; killed when dropped.
pub struct Server {
    pub child: Child,
    pub addr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn start(data: &Path, roots: &[&Path], extra_env: &[(&str, &str)]) -> Server {
    start_with_args(data, roots, extra_env, &["--min-free-mb", "1"])
}

/// [`start`] with more flags (`--min-free-mb` among them: the default floor does not apply in tests).
pub fn start_with_args(
    data: &Path,
    roots: &[&Path],
    extra_env: &[(&str, &str)],
    args: &[&str],
) -> Server {
    let mut c = Command::new(bin());
    c.args([
        "serve",
        "--data",
        data.to_str().unwrap(),
        "--addr",
        "127.0.0.1:0",
    ])
    .args([
        "--max-body",
        "65536",
        "--max-images",
        "1000",
        "--max-upload",
        "4000000",
    ])
    .args(args)
    .env("VAPO_TOKENS", TOKEN)
    .env("RAYON_NUM_THREADS", "2")
    .env_remove("VAPO_FAULT_AFTER_IMAGES")
    .stderr(Stdio::piped())
    .stdout(Stdio::null());
    for r in roots {
        c.args(["--models-root", r.to_str().unwrap()]);
    }
    for (k, v) in extra_env {
        c.env(k, v);
    }
    let mut child = c.spawn().unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines
            .next()
            .expect("serve exited before listening")
            .unwrap();
        if let Some(a) = line.strip_prefix("listening on http://") {
            break a.to_string();
        }
    };
    // Keep draining stderr so the server never blocks on a full pipe.
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            eprintln!("[serve] {l}");
        }
    });
    Server { child, addr }
}

pub fn auth() -> [(&'static str, &'static str); 2] {
    [
        ("Authorization", "Bearer test-token-123"),
        ("Content-Type", "application/json"),
    ]
}

pub fn get(s: &Server, path: &str) -> HttpResponse {
    request(&s.addr, "GET", path, &auth(), b"")
}

pub fn wait_done(s: &Server, id: &str) -> serde_json::Value {
    let t0 = std::time::Instant::now();
    loop {
        let j = get(s, &format!("/v1/jobs/{id}")).json();
        match j["state"].as_str().unwrap() {
            "done" => return j,
            "failed" | "cancelled" => panic!("job ended {j}"),
            _ => {}
        }
        assert!(t0.elapsed().as_secs() < 600, "job did not finish: {j}");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// A small in-process service's configuration on `data` (no model roots, small limits), for tests that
/// open `Service` without the binary.
pub fn small_service_config(data: std::path::PathBuf) -> vapo_synth::service::ServiceConfig {
    vapo_synth::service::ServiceConfig {
        data,
        model_roots: vec![],
        max_images: 10,
        max_pixels: 1 << 20,
        max_path_work: u64::MAX,
        limits: vapo_synth::util::read_limits::ReadLimits::DEFAULT,
        min_free_bytes: 0,
        max_concurrent_uploads: 1,
        max_concurrent_reports: 1,
    }
}
