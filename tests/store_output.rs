//! Outputs in object storage (issue 31), against a real S3-compatible server on loopback (moto's, from
//! `.venv`; skipped with a message where it is not installed): two `batch` workers on one prefix equal
//! a local run object by object; a SIGKILL in the middle of a multipart upload leaves no manifest and the
//! next run resumes; a store answering 503 for a while is retried, one that stays down fails the shard
//! and the next run resumes it; bad URLs, a missing bucket, refused credentials and another spec under
//! the same prefix are clear errors before anything is rendered; credentials never reach a message;
//! `demo` into a bucket equals a local demo, its contact sheet included.

mod common;

use common::bin;
use common::s3::{assert_equal_to_local, FaultProxy, S3Server, SECRET};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

use common::SMALL_JOB as SPEC;

/// Shards of over 5 MiB (PNG colour, EXR depth at 640 x 480), so their tars go up in several parts.
const BIG_SPEC: &str = r#"{
  "objects": [{"builtin": "can"}, {"builtin": "spool"}],
  "counts": {"images": 24, "views_per_scene": 4, "objects_per_scene": [2, 2]},
  "camera": {"fx": 800, "fy": 800, "cx": 320, "cy": 240, "width": 640, "height": 480},
  "scene": {"camera_distance": [400, 550]},
  "keypoints": {"n": 64, "k": 8},
  "output": {"chunk_size": 12, "layout": "webdataset", "rgb": "png", "depth": "exr"},
  "seed": 4
}"#;

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs the binary with `env`; returns its output (stderr checked for the secret).
fn run(args: &[&str], env: &[(&'static str, String)]) -> Output {
    let mut c = Command::new(bin());
    c.args(args)
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("AWS_PROFILE");
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !all.contains(SECRET),
        "a message shows the secret key: {all}"
    );
    o
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn two_batch_workers_into_s3_equal_a_local_run_object_by_object() {
    let Some(s3) = S3Server::start("two_batch_workers_into_s3") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "job.json", SPEC);
    let spec = spec.to_str().unwrap();
    let local = tmp.path().join("local");
    ok(&run(
        &["batch", spec, "--out", local.to_str().unwrap()],
        &[],
    ));
    s3.create_bucket("train-data");
    let env = s3.env();
    let scratch = tmp.path().join("scratch");
    std::fs::create_dir(&scratch).unwrap();
    for w in ["0", "1"] {
        let o = run(
            &[
                "batch",
                spec,
                "--out",
                "s3://train-data/lm/run1",
                "--worker",
                w,
                "--workers",
                "2",
                "--scratch",
                scratch.to_str().unwrap(),
            ],
            &env,
        );
        ok(&o);
        assert!(
            stderr(&o).contains("-> s3://train-data/lm/run1"),
            "{}",
            stderr(&o)
        );
    }
    // The staging folders are gone.
    assert_eq!(std::fs::read_dir(&scratch).unwrap().count(), 0);
    let down = tmp.path().join("down");
    s3.download("train-data", "lm/run1", &down);
    assert_equal_to_local(&local, &down, &[0, 1]);
    let run0: serde_json::Value =
        serde_json::from_slice(&std::fs::read(down.join("runs/worker-0.json")).unwrap()).unwrap();
    assert_eq!(run0["shards"], serde_json::json!([0, 2]));
    assert_eq!(run0["last_run"]["shards_rendered"], 2);

    // Again: every shard verifies in the store (sizes and sha256 metadata) and is skipped.
    let again = run(&["batch", spec, "--out", "s3://train-data/lm/run1"], &env);
    ok(&again);
    assert!(
        stderr(&again).contains("4 complete shards skipped"),
        "{}",
        stderr(&again)
    );

    // Another spec under the same prefix is refused, naming job.json; nothing is rendered.
    let other = write_spec(
        tmp.path(),
        "other.json",
        &SPEC.replace("\"seed\": 9", "\"seed\": 10"),
    );
    let o = run(
        &[
            "batch",
            other.to_str().unwrap(),
            "--out",
            "s3://train-data/lm/run1",
        ],
        &env,
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o)
            .contains("s3://train-data/lm/run1/job.json: holds the output of another job spec"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("rendered"), "{}", stderr(&o));

    // A prefix whose job.json is absent but whose camera.json differs: the file is named.
    s3.py("s3.put_object(Bucket='train-data', Key='lm/run2/camera.json', Body=b'{}')");
    let o = run(&["batch", spec, "--out", "s3://train-data/lm/run2"], &env);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("s3://train-data/lm/run2/camera.json: differs from this job's"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_urls_missing_buckets_and_refused_credentials_fail_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "job.json", SPEC);
    let spec = spec.to_str().unwrap();
    for (url, want) in [
        ("ftp://host/x", "unknown scheme 'ftp://'"),
        ("s3://UPPER/x", "lowercase"),
        (
            "s3://key:secret@bucket/x",
            "credentials never go in the URL",
        ),
        ("s3://b/a/../c", "'..'"),
    ] {
        let o = run(&["render", spec, "--out", url], &[]);
        assert!(!o.status.success(), "{url}");
        assert!(stderr(&o).contains(want), "{url}: {}", stderr(&o));
    }
    let Some(s3) = S3Server::start("bad_urls_missing_buckets") else {
        return;
    };
    let o = run(
        &["render", spec, "--out", "s3://no-such-bucket/x"],
        &s3.env(),
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("s3://no-such-bucket/x: no such bucket"),
        "{}",
        stderr(&o)
    );
    // Refused credentials: every request answered 403 AccessDenied.
    s3.create_bucket("locked");
    let proxy = FaultProxy::start(s3.port, 403, Arc::new(|_, _, _| true));
    let o = run(
        &["render", spec, "--out", "s3://locked/x"],
        &S3Server::env_for(&proxy.endpoint()),
    );
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("s3://locked/x: the store refused access"), "{e}");
    assert!(e.contains("AWS_ACCESS_KEY_ID"), "{e}");
    assert!(s3.keys("locked", "x").is_empty());
}

#[test]
fn a_sigkill_in_a_multipart_upload_leaves_no_manifest_and_the_next_run_resumes() {
    let Some(s3) = S3Server::start("a_sigkill_in_a_multipart_upload") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "job.json", BIG_SPEC);
    let spec = spec.to_str().unwrap();
    let local = tmp.path().join("local");
    ok(&run(
        &["render", spec, "--out", local.to_str().unwrap()],
        &[],
    ));
    let tar1 = std::fs::metadata(local.join("shard-000001.tar"))
        .unwrap()
        .len();
    assert!(
        tar1 > 2 * (5 << 20),
        "shard 1 is {tar1} bytes: too small for 3 parts of 5 MiB"
    );
    s3.create_bucket("wds");
    let mut env = s3.env();
    env.push(("VAPO_STORE_PART_MIB", "5".to_string()));
    let mut killed = env.clone();
    // Shard 0's tar goes up in parts 1-2; the kill comes after part 1 of shard 1's.
    let parts_of_0 = std::fs::metadata(local.join("shard-000000.tar"))
        .unwrap()
        .len()
        / (5 << 20);
    killed.push(("VAPO_FAULT_KILL_AFTER_PARTS", (parts_of_0 + 1).to_string()));
    let o = run(&["render", spec, "--out", "s3://wds/a"], &killed);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        o.status.signal(),
        Some(9),
        "killed by SIGKILL: {}",
        stderr(&o)
    );
    let keys = s3.keys("wds", "a");
    assert!(
        keys.contains(&"manifests/shard-000000.json".to_string()),
        "{keys:?}"
    );
    assert!(
        !keys.contains(&"manifests/shard-000001.json".to_string()),
        "{keys:?}"
    );
    assert!(!keys.contains(&"shard-000001.tar".to_string()), "{keys:?}");
    // The open multipart upload is listed for cleanup (docs/scaling-out.md: a lifecycle rule).
    let open = s3.py(
        "r = s3.list_multipart_uploads(Bucket='wds', Prefix='a/')\nprint([u['Key'] for u in r.get('Uploads', [])])",
    );
    assert!(open.contains("a/shard-000001.tar"), "{open}");

    let o = run(&["render", spec, "--out", "s3://wds/a"], &env);
    ok(&o);
    assert!(
        stderr(&o).contains("1 complete shards skipped"),
        "{}",
        stderr(&o)
    );
    let down = tmp.path().join("down");
    s3.download("wds", "a", &down);
    assert_equal_to_local(&local, &down, &[0]);
}

#[test]
fn a_store_answering_503_is_retried_and_one_that_stays_down_fails_the_shard_until_a_rerun() {
    let Some(s3) = S3Server::start("a_store_answering_503") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(
        tmp.path(),
        "job.json",
        &SPEC.replace(
            "\"chunk_size\": 2",
            "\"chunk_size\": 2, \"layout\": \"webdataset\"",
        ),
    );
    let spec = spec.to_str().unwrap();
    let local = tmp.path().join("local");
    ok(&run(
        &["render", spec, "--out", local.to_str().unwrap()],
        &[],
    ));
    s3.create_bucket("flaky");

    // Every third request of the first 30 answered 503: all retried, the output complete.
    let flaky = FaultProxy::start(s3.port, 503, Arc::new(|_, _, k| k < 30 && k % 3 == 1));
    let o = run(
        &["render", spec, "--out", "s3://flaky/a"],
        &S3Server::env_for(&flaky.endpoint()),
    );
    ok(&o);
    assert!(flaky.failed.load(std::sync::atomic::Ordering::SeqCst) >= 5);
    let down = tmp.path().join("down-a");
    s3.download("flaky", "a", &down);
    assert_equal_to_local(&local, &down, &[0]);

    // Down for shard 2's tar: the run fails naming it, after 2 retries; shards 0 and 1 are complete.
    let down_proxy = FaultProxy::start(
        s3.port,
        503,
        Arc::new(|m, p, _| m == "PUT" && p.contains("shard-000002.tar")),
    );
    let mut env = S3Server::env_for(&down_proxy.endpoint());
    env.push(("VAPO_STORE_MAX_RETRIES", "2".to_string()));
    let o = run(&["render", spec, "--out", "s3://flaky/b"], &env);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("uploading s3://flaky/b/shard-000002.tar"), "{e}");
    assert!(e.contains("503"), "{e}");
    let keys = s3.keys("flaky", "b");
    assert!(
        keys.contains(&"manifests/shard-000001.json".to_string()),
        "{keys:?}"
    );
    assert!(
        !keys.contains(&"manifests/shard-000002.json".to_string()),
        "{keys:?}"
    );
    // The store is back: the next run renders what is missing.
    let o = run(&["render", spec, "--out", "s3://flaky/b"], &s3.env());
    ok(&o);
    // Shard 3 may have completed while shard 2's upload was retried.
    let e = stderr(&o);
    assert!(
        e.contains(" 2 complete shards skipped") || e.contains(" 3 complete shards skipped"),
        "{e}"
    );
    let down = tmp.path().join("down-b");
    s3.download("flaky", "b", &down);
    assert_equal_to_local(&local, &down, &[0]);
}

#[test]
fn demo_into_s3_equals_a_local_demo_contact_sheet_included() {
    let Some(s3) = S3Server::start("demo_into_s3") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let local = tmp.path().join("local");
    ok(&run(&["demo", "--out", local.to_str().unwrap()], &[]));
    s3.create_bucket("demo");
    let scratch = tmp.path().join("scratch");
    std::fs::create_dir(&scratch).unwrap();
    let o = run(
        &[
            "demo",
            "--out",
            "s3://demo/d",
            "--scratch",
            scratch.to_str().unwrap(),
        ],
        &s3.env(),
    );
    ok(&o);
    assert!(
        stderr(&o).contains("contact sheet: s3://demo/d/contact_sheet.png"),
        "{}",
        stderr(&o)
    );
    let down = tmp.path().join("down");
    s3.download("demo", "d", &down);
    // The sheet drawn from the images read back from the store equals the local demo's, and so does
    // every other object.
    assert_equal_to_local(&local, &down, &[0]);
    assert_eq!(std::fs::read_dir(&scratch).unwrap().count(), 0);
}
