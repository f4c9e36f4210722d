//! `serve` under hostile use, through the real binary on loopback: every class of hostile upload or
//! request is answered with a 4xx JSON error (with `code` and the request id) within seconds by the same
//! process, which then completes an ordinary job; a poison job (a panic) and a job that takes the server
//! down twice end `failed` while the job behind them completes; DELETE racing the worker's pick-up never
//! loses a cancellation; SIGTERM requeues the running job and exits 0; a second server on the same data
//! folder refuses to start; DELETE with `purge` frees a finished job's files.

mod common;

use common::files::{png, png_declaring, tar_of};
use common::http::{request, HttpResponse};
use common::server::{auth, get, start, start_with_args, wait_done, Server};
use std::io::{Read, Write};
use std::time::{Duration, Instant};
use vapo_synth::objects::Builtin;

/// A small ordinary job: 4 images of 80x60 in one webdataset shard.
const SMALL: &str = r#"{
  "objects": [{"builtin": "mug"}, {"builtin": "brick"}],
  "counts": {"images": 4, "views_per_scene": 2, "objects_per_scene": [1, 2]},
  "camera": {"fx": 100, "fy": 100, "cx": 40, "cy": 30, "width": 80, "height": 60},
  "keypoints": {"n": 32, "k": 4},
  "output": {"layout": "webdataset"},
  "seed": 3
}"#;

/// A job whose one shard takes long: 400 images of 320 x 240 in a single shard.
fn long_job(seed: u64) -> String {
    SMALL
        .replace("\"images\": 4", "\"images\": 400")
        .replace(
            r#""fx": 100, "fy": 100, "cx": 40, "cy": 30, "width": 80, "height": 60"#,
            r#""fx": 400, "fy": 400, "cx": 160, "cy": 120, "width": 320, "height": 240"#,
        )
        .replace(
            "\"layout\": \"webdataset\"",
            "\"layout\": \"webdataset\", \"chunk_size\": 400",
        )
        .replace("\"seed\": 3", &format!("\"seed\": {seed}"))
}

fn post(s: &Server, path: &str, content_type: &str, body: &[u8]) -> HttpResponse {
    request(
        &s.addr,
        "POST",
        path,
        &[
            ("Authorization", "Bearer test-token-123"),
            ("Content-Type", content_type),
        ],
        body,
    )
}

/// POSTs a job spec and returns the new job's id.
fn post_job(s: &Server, spec: &str) -> String {
    let r = post(s, "/v1/jobs", "application/json", spec.as_bytes());
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    r.json()["id"].as_str().unwrap().to_string()
}

fn upload(s: &Server, name: &str, bytes: &[u8]) -> HttpResponse {
    post(
        s,
        &format!("/v1/objects?filename={name}"),
        "application/octet-stream",
        bytes,
    )
}

fn brick_obj(mtllib: &str) -> Vec<u8> {
    let m = Builtin::Brick.mesh();
    let mut s = format!("mtllib {mtllib}\nusemtl m\n");
    for p in &m.positions {
        s.push_str(&format!("v {} {} {}\nvt 0.5 0.5\n", p.x, p.y, p.z));
    }
    for t in &m.triangles {
        s.push_str(&format!(
            "f {0}/{0} {1}/{1} {2}/{2}\n",
            t[0] + 1,
            t[1] + 1,
            t[2] + 1
        ));
    }
    s.into_bytes()
}

fn brick_ply(extra_header: &str, vertex_count: Option<&str>) -> Vec<u8> {
    let mut ply = Vec::new();
    vapo_synth::objects::ply::write_ply_binary(&Builtin::Brick.mesh(), &mut ply);
    let text = String::from_utf8_lossy(&ply).into_owned();
    let n = Builtin::Brick.mesh().positions.len();
    let mut out = text.replacen(
        "comment written",
        &format!("{extra_header}comment written"),
        1,
    );
    if let Some(c) = vertex_count {
        out = out.replacen(
            &format!("element vertex {n}"),
            &format!("element vertex {c}"),
            1,
        );
    }
    // The binary body is not UTF-8: splice the new header onto the original body.
    let body_at = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let head_end = out.find("end_header\n").unwrap() + 11;
    let mut bytes = out.as_bytes()[..head_end].to_vec();
    bytes.extend_from_slice(&ply[body_at..]);
    bytes
}

fn gltf(buffer_uri: &str, root_children: &str) -> Vec<u8> {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":{root_children}}},{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
"buffers":[{{"uri":"{buffer_uri}","byteLength":36}}],
"bufferViews":[{{"buffer":0,"byteLength":36}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}}]}}"#
    )
    .into_bytes()
}

/// Asserts a 4xx JSON error with a `code`, the request id of its header, answered within 10 s.
fn assert_refused(what: &str, r: &HttpResponse, status: u16, t0: Instant) -> serde_json::Value {
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "{what}: took {:?}",
        t0.elapsed()
    );
    assert_eq!(
        r.status,
        status,
        "{what}: {}",
        String::from_utf8_lossy(&r.body)
    );
    let j = r.json();
    assert!(j["code"].is_string(), "{what}: no code in {j}");
    assert!(j["error"].is_string(), "{what}: no error in {j}");
    assert_eq!(
        j["request_id"].as_str(),
        r.header("x-request-id"),
        "{what}: the body's request id is the header's"
    );
    j
}

#[test]
fn hostile_uploads_and_requests_get_4xx_json_in_seconds_and_the_server_then_renders() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    let passwd_size = std::fs::metadata("/etc/passwd")
        .map(|m| m.len())
        .unwrap_or(0);
    let uploads: Vec<(&str, HttpResponse, Instant)> = {
        let mut v = Vec::new();
        let mut go = |what: &'static str, f: &dyn Fn() -> HttpResponse| {
            let t0 = Instant::now();
            v.push((what, f(), t0));
        };
        go("ply with a huge vertex count", &|| {
            upload(&s, "m.ply", &brick_ply("", Some("4000000000000")))
        });
        go("ply TextureFile absolute", &|| {
            upload(
                &s,
                "m.ply",
                &brick_ply("comment TextureFile /etc/passwd\n", None),
            )
        });
        go("obj mtllib /etc/passwd", &|| {
            upload(&s, "m.obj", &brick_obj("/etc/passwd"))
        });
        go("obj mtllib ../../x", &|| {
            upload(&s, "m.obj", &brick_obj("../../x"))
        });
        go("obj mtllib /dev/zero", &|| {
            upload(&s, "m.obj", &brick_obj("/dev/zero"))
        });
        go("gltf buffer /etc/passwd", &|| {
            upload(&s, "m.gltf", &gltf("/etc/passwd", "[1]"))
        });
        go("gltf buffer /dev/zero", &|| {
            upload(&s, "m.gltf", &gltf("/dev/zero", "[1]"))
        });
        go("gltf node cycle", &|| {
            upload(&s, "m.gltf", &gltf("data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA", "[0, 1]"))
        });
        go("bundle with a 2^31 x 2^31 texture", &|| {
            let mtl = b"newmtl m\nmap_Kd t.png\n";
            let tar = tar_of(&[
                ("m.obj", &brick_obj("m.mtl")),
                ("m.mtl", mtl),
                ("t.png", &png_declaring(png(4, 4), 1 << 31, 1 << 31)),
            ]);
            post(&s, "/v1/objects", "application/x-tar", &tar)
        });
        go("tar with a symlink", &|| {
            let mut b = tar::Builder::new(Vec::new());
            let mut h = tar::Header::new_ustar();
            h.set_size(brick_obj("m.mtl").len() as u64);
            h.set_mode(0o644);
            b.append_data(&mut h, "m.obj", &brick_obj("m.mtl")[..])
                .unwrap();
            let mut l = tar::Header::new_ustar();
            l.set_entry_type(tar::EntryType::Symlink);
            l.set_size(0);
            b.append_link(&mut l, "m.mtl", "/etc/passwd").unwrap();
            post(
                &s,
                "/v1/objects",
                "application/x-tar",
                &b.into_inner().unwrap(),
            )
        });
        v
    };
    for (what, r, t0) in &uploads {
        let j = assert_refused(what, r, 422, *t0);
        let text = j.to_string();
        assert!(
            !text.contains("root:"),
            "{what}: leaks file content: {text}"
        );
        if passwd_size > 0 {
            assert!(
                !text.contains(&format!(" {passwd_size} ")),
                "{what}: leaks the size of /etc/passwd: {text}"
            );
        }
    }
    let field = |i: usize| {
        uploads[i].1.json()["field"]
            .as_str()
            .unwrap_or("")
            .to_string()
    };
    assert_eq!(field(9), "m.mtl", "the symlink member is named");
    assert!(uploads[2].1.json()["error"]
        .as_str()
        .unwrap()
        .contains("mtllib"));
    // Nothing half-stored.
    let stored: Vec<_> = std::fs::read_dir(data.join("objects"))
        .map(|d| d.flatten().collect())
        .unwrap_or_default();
    assert!(stored.is_empty(), "refused uploads left {stored:?}");

    // Content types: only the documented ones.
    let spec = SMALL.as_bytes();
    let t0 = Instant::now();
    let none = request(
        &s.addr,
        "POST",
        "/v1/jobs",
        &[("Authorization", "Bearer test-token-123")],
        spec,
    );
    assert_eq!(
        assert_refused("no content type", &none, 415, t0)["code"],
        "unsupported_media_type"
    );
    assert_refused(
        "jsonx",
        &post(&s, "/v1/jobs", "application/jsonx", spec),
        415,
        t0,
    );
    assert_refused(
        "upload as text",
        &post(&s, "/v1/objects?filename=m.obj", "text/plain", b"v 0 0 0"),
        415,
        t0,
    );
    assert_refused(
        "report without json",
        &post(&s, "/v1/reports/visibility", "text/plain", b"{}"),
        415,
        t0,
    );
    // Bearer in any case; a wrong token is 401 with its code.
    let lower = request(
        &s.addr,
        "GET",
        "/v1/jobs",
        &[("Authorization", "bearer test-token-123")],
        b"",
    );
    assert_eq!(lower.status, 200);
    let wrong = request(
        &s.addr,
        "GET",
        "/v1/jobs",
        &[("Authorization", "Bearer nope")],
        b"",
    );
    assert_eq!(
        assert_refused("wrong token", &wrong, 401, t0)["code"],
        "unauthorized"
    );

    // The same process then renders an ordinary job.
    assert_eq!(get(&s, "/healthz").status, 200);
    let r = post(&s, "/v1/jobs", "application/json; charset=utf-8", spec);
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_str().unwrap().to_string();
    wait_done(&s, &id);
}

/// Sends a raw request with the given `Host` header and returns the status.
fn status_with_host(addr: &str, host: &str) -> u16 {
    let request = format!("GET /v1/jobs HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    let (_, out) = send_raw(addr, request.as_bytes());
    out.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// Writes `bytes` on a new connection and reads until the server closes it (at most 20 s); returns how
/// long the server took to close and what it sent.
fn send_raw(addr: &str, bytes: &[u8]) -> (Duration, String) {
    let mut c = std::net::TcpStream::connect(addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    c.write_all(bytes).unwrap();
    let t0 = Instant::now();
    let mut buf = Vec::new();
    let _ = c.read_to_end(&mut buf);
    (t0.elapsed(), String::from_utf8_lossy(&buf).into_owned())
}

#[test]
fn a_tokenless_server_answers_only_loopback_host_names_and_refuses_a_second_server() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[("VAPO_TOKENS", "")]);
    let port = s.addr.rsplit(':').next().unwrap().to_string();
    for host in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        "[::1]".into(),
    ] {
        assert_eq!(status_with_host(&s.addr, &host), 200, "{host}");
    }
    for host in [
        "evil.example",
        "evil.example:8080",
        "127.0.0.1.evil.example",
        "localhost.evil",
    ] {
        assert_eq!(status_with_host(&s.addr, host), 403, "{host}");
    }
    // The data folder is locked: a second server names the holder and exits non-zero.
    let out = std::process::Command::new(common::bin())
        .args([
            "serve",
            "--data",
            data.to_str().unwrap(),
            "--addr",
            "127.0.0.1:0",
        ])
        .env("VAPO_TOKENS", "x")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("in use by another server") && err.contains(&format!("pid {}", s.child.id())),
        "{err}"
    );
    // Below the free-space floor, new work is refused with 507.
    drop(s);
    let full = start_with_args(
        &tmp.path().join("data2"),
        &[],
        &[],
        &["--min-free-mb", "999999999"],
    );
    let t0 = Instant::now();
    let r = post(&full, "/v1/jobs", "application/json", SMALL.as_bytes());
    assert_eq!(
        assert_refused("disk floor", &r, 507, t0)["code"],
        "insufficient_storage"
    );
    let r = upload(&full, "m.obj", &brick_obj("none.mtl"));
    assert_refused("disk floor upload", &r, 507, t0);
}

#[test]
fn a_poison_job_and_a_job_that_kills_the_server_twice_end_failed_and_the_queue_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // A panic in a job: that job fails with the message, the worker lives on.
    {
        let s = start(&data, &[], &[("VAPO_TEST_PANIC_SEED", "666")]);
        let poison = post_job(&s, &SMALL.replace("\"seed\": 3", "\"seed\": 666"));
        let next = post_job(&s, SMALL);
        wait_done(&s, &next);
        let p = get(&s, &format!("/v1/jobs/{poison}")).json();
        assert_eq!(p["state"], "failed", "{p}");
        assert!(p["error"].as_str().unwrap().contains("panicked"), "{p}");
        assert_eq!(get(&s, "/healthz").json()["worker"], "running");
    }
    // SIGKILL while a job renders, twice, without a shard completing: the job is failed at the next
    // start and the job queued behind it completes.
    let mut s = start(&data, &[], &[]);
    let bad = post_job(&s, &long_job(77));
    let after = post_job(&s, &SMALL.replace("\"seed\": 3", "\"seed\": 4"));
    for _ in 0..2 {
        let t0 = Instant::now();
        while get(&s, &format!("/v1/jobs/{bad}")).json()["state"] != "running" {
            assert!(t0.elapsed().as_secs() < 60);
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(1500));
        s.child.kill().unwrap();
        s.child.wait().unwrap();
        s = start(&data, &[], &[]);
    }
    let t0 = Instant::now();
    loop {
        let j = get(&s, &format!("/v1/jobs/{bad}")).json();
        if j["state"] == "failed" {
            assert!(
                j["error"].as_str().unwrap().contains("stopped 2 times"),
                "{j}"
            );
            break;
        }
        assert!(
            t0.elapsed().as_secs() < 60,
            "the crashing job was not failed: {j}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    wait_done(&s, &after);
}

#[test]
fn delete_racing_the_workers_pick_up_is_never_lost() {
    let tmp = tempfile::tempdir().unwrap();
    let s = start(&tmp.path().join("data"), &[], &[]);
    let mut cancelled = Vec::new();
    for i in 0..500 {
        let r = post(
            &s,
            "/v1/jobs",
            "application/json",
            long_job(1000 + i).as_bytes(),
        );
        assert_eq!(r.status, 201);
        let id = r.json()["id"].as_str().unwrap().to_string();
        let d = request(&s.addr, "DELETE", &format!("/v1/jobs/{id}"), &auth(), b"");
        if d.status == 200 {
            cancelled.push(id);
        }
    }
    assert_eq!(
        cancelled.len(),
        500,
        "every DELETE of an active job answers 200"
    );
    // Let the worker settle, then every one is cancelled and stays so.
    std::thread::sleep(Duration::from_secs(3));
    let mut states = std::collections::BTreeMap::new();
    for id in &cancelled {
        let j = get(&s, &format!("/v1/jobs/{id}")).json();
        *states
            .entry(j["state"].as_str().unwrap().to_string())
            .or_insert(0) += 1;
    }
    assert_eq!(states.get("cancelled"), Some(&500), "{states:?}");
}

#[test]
fn sigterm_requeues_the_running_job_and_exits_zero_and_purge_frees_finished_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    // Purge: a done job is not cancelled (409), it is deleted with its files.
    let small = post_job(&s, SMALL);
    wait_done(&s, &small);
    let t0 = Instant::now();
    let r = request(
        &s.addr,
        "DELETE",
        &format!("/v1/jobs/{small}"),
        &auth(),
        b"",
    );
    assert_eq!(
        assert_refused("delete done", &r, 409, t0)["code"],
        "conflict"
    );
    assert!(data.join("jobs").join(&small).is_dir());
    let r = request(
        &s.addr,
        "DELETE",
        &format!("/v1/jobs/{small}?purge=true"),
        &auth(),
        b"",
    );
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert!(!data.join("jobs").join(&small).exists());
    assert_eq!(get(&s, &format!("/v1/jobs/{small}")).status, 404);
    // An uploaded object no job uses is deleted with its folder.
    let o = upload(&s, "m.obj", &brick_obj("none.mtl"));
    assert_eq!(o.status, 201, "{}", String::from_utf8_lossy(&o.body));
    let oid = o.json()["id"].as_str().unwrap().to_string();
    assert!(data.join("objects").join(&oid).is_dir());
    let r = request(
        &s.addr,
        "DELETE",
        &format!("/v1/objects/{oid}"),
        &auth(),
        b"",
    );
    assert_eq!(r.status, 200);
    assert!(!data.join("objects").join(&oid).exists());
    assert_eq!(
        request(
            &s.addr,
            "DELETE",
            &format!("/v1/objects/{oid}"),
            &auth(),
            b""
        )
        .status,
        404
    );

    // SIGTERM while a job renders: exit 0, and the job is queued again, not failed.
    let long = post_job(&s, &long_job(5));
    let t0 = Instant::now();
    while get(&s, &format!("/v1/jobs/{long}")).json()["state"] != "running" {
        assert!(t0.elapsed().as_secs() < 60);
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut s = s;
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(s.child.id() as i32, libc::SIGTERM) }, 0);
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = s.child.try_wait().unwrap() {
            break st;
        }
        assert!(
            t0.elapsed().as_secs() < 60,
            "serve did not stop after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(0));
    let store = vapo_synth::service::store::Store::open(&data.join("vapo.sqlite")).unwrap();
    let j = store.job(&long).unwrap().unwrap();
    assert_eq!(j.state, vapo_synth::service::store::JobState::Queued);
    assert_eq!(
        store.attempts(&long).unwrap(),
        0,
        "a graceful stop is not an attempt"
    );
}

#[test]
fn json_logs_carry_the_request_id_of_the_response_and_slow_clients_time_out() {
    use std::io::{BufRead, BufReader};
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut server = Server {
        child: std::process::Command::new(common::bin())
            .args([
                "serve",
                "--data",
                data.to_str().unwrap(),
                "--addr",
                "127.0.0.1:0",
            ])
            .args([
                "--min-free-mb",
                "1",
                "--log-format",
                "json",
                "--request-timeout-s",
                "1",
            ])
            .env("VAPO_TOKENS", "test-token-123")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
        addr: String::new(),
    };
    let mut lines = BufReader::new(server.child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = first
        .strip_prefix("listening on http://")
        .unwrap()
        .to_string();
    let r = request(&addr, "GET", "/v1/jobs/j-none", &auth(), b"");
    assert_eq!(r.status, 404);
    let rid = r.header("x-request-id").unwrap().to_string();
    assert_eq!(r.json()["request_id"], rid.as_str());
    // Headers sent too slowly: the server closes the connection after --request-timeout-s.
    let (took, _) = send_raw(&addr, b"GET /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n");
    assert!(
        took < Duration::from_secs(10),
        "a slow client held the connection"
    );
    // A body sent too slowly: the request ends (408 or a closed connection) instead of waiting.
    let (took, text) = send_raw(
        &addr,
        b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer test-token-123\r\n\
          Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"objects\"",
    );
    assert!(
        took < Duration::from_secs(10),
        "a slow body held the request"
    );
    assert!(
        text.is_empty() || text.starts_with("HTTP/1.1 408"),
        "{text}"
    );
    drop(server);
    // The log has one JSON object per line; the request's line has its id, method, path, status.
    let logged: Vec<serde_json::Value> = lines
        .map_while(Result::ok)
        .map(|l| serde_json::from_str(&l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    let line = logged
        .iter()
        .find(|v| v["request_id"] == rid.as_str())
        .unwrap_or_else(|| panic!("no log line for {rid}: {logged:?}"));
    assert_eq!(
        (
            &line["method"],
            &line["path"],
            &line["status"],
            &line["job_id"]
        ),
        (
            &serde_json::json!("GET"),
            &serde_json::json!("/v1/jobs/j-none"),
            &serde_json::json!(404),
            &serde_json::json!("j-none")
        )
    );
    assert!(line["latency_ms"].is_number());
}

#[test]
fn concurrent_identical_uploads_store_one_object_and_leave_no_temporary_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    let mtl = b"newmtl m\nmap_Kd t.png\n";
    let bundle = tar_of(&[
        ("m.obj", &brick_obj("m.mtl")),
        ("m.mtl", mtl),
        ("t.png", &png(8, 8)),
    ]);
    let statuses: Vec<(u16, String)> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..8)
            .map(|_| {
                sc.spawn(|| {
                    let r = post(&s, "/v1/objects", "application/x-tar", &bundle);
                    let id = if r.status < 300 {
                        r.json()["id"].as_str().unwrap().to_string()
                    } else {
                        String::new()
                    };
                    (r.status, id)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    // Stored (201), already stored (200), or refused while --max-concurrent-uploads are busy (429).
    assert!(
        statuses.iter().all(|(st, _)| [200, 201, 429].contains(st)),
        "{statuses:?}"
    );
    let ids: std::collections::BTreeSet<&String> = statuses
        .iter()
        .filter(|(st, _)| *st < 300)
        .map(|(_, id)| id)
        .collect();
    assert_eq!(ids.len(), 1, "one content id: {statuses:?}");
    let entries: Vec<String> = std::fs::read_dir(data.join("objects"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        entries,
        vec![(*ids.iter().next().unwrap()).clone()],
        "no partial or temporary folder"
    );
    // The stored object is complete: a job renders it.
    let id = ids.iter().next().unwrap();
    let spec = SMALL.replace(
        r#"{"builtin": "mug"}, {"builtin": "brick"}"#,
        &format!(r#"{{"object": "{id}", "obj_id": 1}}"#),
    );
    wait_done(&s, &post_job(&s, &spec));
}

#[test]
fn every_error_has_a_json_body_with_a_code_and_healthz_reports_a_stopped_worker() {
    let tmp = tempfile::tempdir().unwrap();
    let s = start(&tmp.path().join("data"), &[], &[]);
    let t0 = Instant::now();
    // Answered by the framework, not a handler: still JSON with a code and the request id.
    let r = request(&s.addr, "PATCH", "/v1/jobs", &auth(), b"");
    assert_eq!(
        assert_refused("PATCH", &r, 405, t0)["code"],
        "method_not_allowed"
    );
    let r = get(&s, "/v1/nothing-here");
    assert_eq!(
        assert_refused("unknown path", &r, 404, t0)["code"],
        "not_found"
    );
    drop(s);

    // A service whose worker is not running: /healthz answers 503 (the server here runs in-process
    // without starting the worker thread).
    use vapo_synth::service::Service;
    let service = Service::open(common::server::small_service_config(
        tmp.path().join("data2"),
    ))
    .unwrap();
    assert!(!service.worker_alive());
    let state = vapo_synth::server::AppState {
        service,
        tokens: std::sync::Arc::new(vec![]),
        metrics: Default::default(),
        openapi: axum::body::Bytes::from_static(b"{}"),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let app = vapo_synth::server::router(state, 1 << 16, 1 << 16);
    rt.spawn(async move { axum::serve(listener, app).await });
    let r = request(&addr, "GET", "/healthz", &[], b"");
    assert_eq!(r.status, 503);
    assert_eq!(r.json()["worker"], "stopped");
}
