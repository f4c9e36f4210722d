//! A real S3-compatible server on loopback for the object-store tests: moto's server from PyPI (the
//! test script installs it into `.venv`), plus a fault proxy that answers 503 in front of it.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The venv's python, when moto and boto3 are installed there.
pub fn moto_python(test: &str) -> Option<PathBuf> {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let ok = py.is_file()
        && Command::new(&py)
            .args(["-c", "import moto.server, boto3"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        Some(py)
    } else {
        eprintln!(
            "SKIP {test}: no moto server in .venv (bash scripts/test.sh installs tests/python/requirements.txt)"
        );
        None
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A moto server, killed on drop.
pub struct S3Server {
    child: Child,
    python: PathBuf,
    pub port: u16,
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub const KEY_ID: &str = "vapo-test-key-id";
pub const SECRET: &str = "vapo-test-secret-do-not-print";

impl S3Server {
    /// Starts moto on a free loopback port and waits until it answers.
    pub fn start(test: &str) -> Option<S3Server> {
        let python = moto_python(test)?;
        let port = free_port();
        let child = Command::new(&python)
            .args([
                "-m",
                "moto.server",
                "-H",
                "127.0.0.1",
                "-p",
                &port.to_string(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("moto starts");
        let s = S3Server {
            child,
            python,
            port,
        };
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(t0.elapsed() < Duration::from_secs(60), "moto did not start");
            std::thread::sleep(Duration::from_millis(100));
        }
        Some(s)
    }

    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// The environment the binary gets: credentials and the endpoint, nothing from a profile.
    pub fn env_for(endpoint: &str) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ACCESS_KEY_ID", KEY_ID.to_string()),
            ("AWS_SECRET_ACCESS_KEY", SECRET.to_string()),
            ("AWS_REGION", "us-east-1".to_string()),
            ("AWS_ENDPOINT", endpoint.to_string()),
            ("AWS_ALLOW_HTTP", "true".to_string()),
            ("HOME", "/nonexistent".to_string()),
        ]
    }

    pub fn env(&self) -> Vec<(&'static str, String)> {
        Self::env_for(&self.endpoint())
    }

    /// Runs python `code` with `s3` a boto3 client of this server; returns stdout.
    pub fn py(&self, code: &str) -> String {
        let prelude = format!(
            "import boto3, json, os, sys\ns3 = boto3.client('s3', endpoint_url='{}', aws_access_key_id='{KEY_ID}', aws_secret_access_key='{SECRET}', region_name='us-east-1')\n",
            self.endpoint()
        );
        let o = Command::new(&self.python)
            .args(["-c", &(prelude + code)])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "python failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8(o.stdout).unwrap()
    }

    pub fn create_bucket(&self, bucket: &str) {
        self.py(&format!("s3.create_bucket(Bucket='{bucket}')"));
    }

    /// Every object under `prefix/` of `bucket` into `dir` (keys relative to the prefix).
    pub fn download(&self, bucket: &str, prefix: &str, dir: &Path) {
        self.py(&format!(
            "p = s3.get_paginator('list_objects_v2')\n\
             for page in p.paginate(Bucket='{bucket}', Prefix='{prefix}/'):\n\
             \x20   for o in page.get('Contents', []):\n\
             \x20       rel = o['Key'][len('{prefix}/'):]\n\
             \x20       dest = os.path.join(r'{}', rel)\n\
             \x20       os.makedirs(os.path.dirname(dest), exist_ok=True)\n\
             \x20       s3.download_file('{bucket}', o['Key'], dest)\n",
            dir.display()
        ));
    }

    /// The keys under `prefix/` (relative to it).
    pub fn keys(&self, bucket: &str, prefix: &str) -> Vec<String> {
        let out = self.py(&format!(
            "p = s3.get_paginator('list_objects_v2')\n\
             for page in p.paginate(Bucket='{bucket}', Prefix='{prefix}/'):\n\
             \x20   for o in page.get('Contents', []):\n\
             \x20       print(o['Key'][len('{prefix}/'):])\n"
        ));
        let mut k: Vec<String> = out.lines().map(str::to_string).collect();
        k.sort();
        k
    }
}

/// An HTTP/1.1 proxy in front of a server that answers `503 Service Unavailable` to the requests
/// `fail` picks, and forwards the others (one request per connection).
pub struct FaultProxy {
    pub port: u16,
    /// The status the picked requests get.
    status: u16,
    stop: Arc<AtomicBool>,
    /// Requests answered 503 so far.
    pub failed: Arc<AtomicU64>,
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = TcpStream::connect(("127.0.0.1", self.port));
    }
}

/// Picks, from a request's method and path and the count of requests seen, those answered 503.
pub type FailRule = dyn Fn(&str, &str, u64) -> bool + Send + Sync;

impl FaultProxy {
    /// A proxy answering `status` (503, or 403 for a refused credential) to the requests `fail` picks.
    pub fn start(upstream: u16, status: u16, fail: Arc<FailRule>) -> FaultProxy {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let failed = Arc::new(AtomicU64::new(0));
        let seen = Arc::new(AtomicU64::new(0));
        let (stop2, failed2) = (stop.clone(), failed.clone());
        std::thread::spawn(move || {
            for conn in listener.incoming() {
                if stop2.load(Ordering::SeqCst) {
                    return;
                }
                let Ok(conn) = conn else { continue };
                let (fail, failed, seen) = (fail.clone(), failed2.clone(), seen.clone());
                std::thread::spawn(move || {
                    let _ = proxy_one(conn, upstream, status, &*fail, &failed, &seen);
                });
            }
        });
        FaultProxy {
            port,
            status,
            stop,
            failed,
        }
    }

    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }
}

fn proxy_one(
    conn: TcpStream,
    upstream: u16,
    status: u16,
    fail: &FailRule,
    failed: &AtomicU64,
    seen: &AtomicU64,
) -> std::io::Result<()> {
    let mut reader = BufReader::new(conn.try_clone()?);
    let mut head = Vec::new();
    let mut content_length = 0usize;
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            return Ok(());
        }
        if line == "\r\n" {
            break;
        }
        let lower = line.to_ascii_lowercase();
        if let Some(v) = lower.strip_prefix("content-length:") {
            content_length = v.trim().parse().unwrap_or(0);
        }
        if lower.starts_with("connection:") {
            continue;
        }
        head.extend_from_slice(line.as_bytes());
    }
    let mut body = vec![0u8; content_length];
    reader.read_exact(&mut body)?;
    let first = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or("")
        .to_string();
    let mut parts = first.split(' ');
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let k = seen.fetch_add(1, Ordering::SeqCst);
    let mut conn = conn;
    if fail(method, path, k) {
        failed.fetch_add(1, Ordering::SeqCst);
        let (reason, body) = match status {
            403 => (
                "Forbidden",
                "<Error><Code>AccessDenied</Code><Message>Access Denied</Message></Error>",
            ),
            _ => ("Service Unavailable", ""),
        };
        conn.write_all(
            format!(
                "HTTP/1.1 {status} {reason}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .as_bytes(),
        )?;
        return Ok(());
    }
    let mut up = TcpStream::connect(("127.0.0.1", upstream))?;
    up.write_all(&head)?;
    up.write_all(b"Connection: close\r\n\r\n")?;
    up.write_all(&body)?;
    std::io::copy(&mut up, &mut conn)?;
    Ok(())
}

/// A local run's `job.json` as a store holds it: `last_run` null, the same text otherwise.
pub fn spec_part_of(job_json: &[u8]) -> Vec<u8> {
    let mut v: serde_json::Value = serde_json::from_slice(job_json).unwrap();
    v["last_run"] = serde_json::Value::Null;
    (serde_json::to_string_pretty(&v).unwrap() + "\n").into_bytes()
}

/// The downloaded objects equal the local run's files, byte for byte (job.json: its spec part), and
/// the only other objects are the workers' run summaries.
pub fn assert_equal_to_local(local: &Path, downloaded: &Path, workers: &[u64]) {
    let want = super::snapshot(local);
    let got = super::snapshot(downloaded);
    let mut got_files: Vec<&PathBuf> = got.iter().map(|(p, _)| p).collect();
    for w in workers {
        let run = PathBuf::from(format!("runs/worker-{w}.json"));
        let i = got_files
            .iter()
            .position(|p| **p == run)
            .unwrap_or_else(|| panic!("no {}", run.display()));
        got_files.remove(i);
    }
    let want_files: Vec<&PathBuf> = want.iter().map(|(p, _)| p).collect();
    assert_eq!(got_files, want_files, "the same objects as local files");
    for (p, bytes) in &want {
        let there = &got.iter().find(|(q, _)| q == p).unwrap().1;
        if p == Path::new("job.json") {
            assert_eq!(*there, spec_part_of(bytes), "job.json's spec part");
        } else {
            assert!(
                there == bytes,
                "{} differs from the local run's",
                p.display()
            );
        }
    }
}
