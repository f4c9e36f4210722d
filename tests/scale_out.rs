//! The scale-out recipes in docker/ run for real: the exact command of the Kubernetes Indexed Job manifest
//! and the Slurm array script, run locally once per index with the index variables their schedulers set,
//! together give the same bytes as one `batch` run; the Dockerfile builds with the README's command.

mod common;

use common::{bin, snapshot_without_job_json};
use std::path::{Path, PathBuf};
use std::process::Command;

use common::SMALL_JOB as SPEC;

fn docker(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docker")
        .join(name)
}

fn run_ok(c: &mut Command) {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The spec written into `dir`, and one `batch` run of it into `dir/one` (no scheduler variables).
fn one_batch_run(dir: &Path) -> (PathBuf, PathBuf) {
    let spec = dir.join("job.json");
    std::fs::write(&spec, SPEC).unwrap();
    let one = dir.join("one");
    run_ok(
        Command::new(bin())
            .args([
                "batch",
                spec.to_str().unwrap(),
                "--out",
                one.to_str().unwrap(),
            ])
            .env_remove("JOB_COMPLETION_INDEX")
            .env_remove("SLURM_ARRAY_TASK_ID"),
    );
    (spec, one)
}

/// `PATH` with the built binary's folder first, as the Slurm script finds `vapo-synth`.
fn path_with_binary() -> String {
    format!(
        "{}:{}",
        bin().parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

/// The manifest's container command with its paths replaced (`from`, `to` pairs).
fn k8s_args(command: &[String], replace: &[(&str, &Path)]) -> Vec<String> {
    command[1..]
        .iter()
        .map(|a| {
            replace
                .iter()
                .find(|(from, _)| a == from)
                .map_or_else(|| a.clone(), |(_, to)| to.display().to_string())
        })
        .collect()
}

#[test]
fn the_kubernetes_and_slurm_recipes_together_equal_one_batch_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (spec, one) = one_batch_run(tmp.path());
    let want = snapshot_without_job_json(&one);

    // Kubernetes: the container's command and the number of completions, from the manifest.
    let (command, completions) = k8s_command("k8s-indexed-job.yaml");
    assert_eq!(command[0], "vapo-synth");
    let k8s_out = tmp.path().join("k8s");
    for i in 0..completions {
        let args = k8s_args(&command, &[("/jobs/job.json", &spec), ("/out", &k8s_out)]);
        run_ok(
            Command::new(bin())
                .args(&args)
                .env("JOB_COMPLETION_INDEX", i.to_string())
                .env_remove("SLURM_ARRAY_TASK_ID"),
        );
    }
    assert_eq!(
        snapshot_without_job_json(&k8s_out),
        want,
        "Kubernetes indices"
    );

    // Slurm: the script itself, once per array index (an array starting at 1, to check the offset).
    let script = std::fs::read_to_string(docker("slurm-array.sh")).unwrap();
    let array = script
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array="))
        .expect("#SBATCH --array");
    let (a, b) = array.split_once('-').unwrap();
    let count = b.trim().parse::<u32>().unwrap() - a.trim().parse::<u32>().unwrap() + 1;
    let slurm_out = tmp.path().join("slurm");
    let path = path_with_binary();
    for task in 1..=count {
        run_ok(
            Command::new("bash")
                .arg(docker("slurm-array.sh"))
                .env("PATH", &path)
                .env("JOB", &spec)
                .env("OUT", &slurm_out)
                .env("SLURM_ARRAY_TASK_ID", task.to_string())
                .env("SLURM_ARRAY_TASK_MIN", "1")
                .env("SLURM_ARRAY_TASK_COUNT", count.to_string())
                .env_remove("JOB_COMPLETION_INDEX"),
        );
    }
    assert_eq!(
        snapshot_without_job_json(&slurm_out),
        want,
        "Slurm array tasks"
    );
}

/// The manifest's container command and completions.
fn k8s_command(name: &str) -> (Vec<String>, u32) {
    let manifest = std::fs::read_to_string(docker(name)).unwrap();
    let command: Vec<String> = manifest
        .lines()
        .find_map(|l| l.trim().strip_prefix("command:"))
        .map(|c| serde_json::from_str(c.trim()).expect("command is a one-line JSON-style list"))
        .expect("a command line");
    let completions: u32 = manifest
        .lines()
        .find_map(|l| l.trim().strip_prefix("completions:"))
        .and_then(|n| n.trim().parse().ok())
        .expect("completions");
    (command, completions)
}

#[test]
fn the_kubernetes_and_slurm_recipes_writing_to_a_bucket_equal_one_local_batch_run() {
    let Some(s3) = common::s3::S3Server::start("recipes writing to a bucket") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (spec, local) = one_batch_run(tmp.path());
    let (command, completions) = k8s_command("k8s-indexed-job-s3.yaml");
    let url = command
        .iter()
        .find(|a| a.starts_with("s3://"))
        .expect("an s3:// output")
        .clone();
    let (bucket, prefix) = url["s3://".len()..].split_once('/').unwrap();
    s3.create_bucket(bucket);
    let scratch = tmp.path().join("scratch");
    std::fs::create_dir(&scratch).unwrap();
    for i in 0..completions {
        let args = k8s_args(
            &command,
            &[("/jobs/job.json", &spec), ("/scratch", &scratch)],
        );
        let mut c = Command::new(bin());
        c.args(&args)
            .env("JOB_COMPLETION_INDEX", i.to_string())
            .env_remove("SLURM_ARRAY_TASK_ID");
        for (k, v) in s3.env() {
            c.env(k, v);
        }
        run_ok(&mut c);
    }
    let down = tmp.path().join("k8s");
    s3.download(bucket, prefix, &down);
    let workers: Vec<u64> = (0..completions as u64).collect();
    common::s3::assert_equal_to_local(&local, &down, &workers);

    // The Slurm script with OUT a bucket and SCRATCH set.
    let path = path_with_binary();
    for task in 0..2 {
        let mut c = Command::new("bash");
        c.arg(docker("slurm-array.sh"))
            .env("PATH", &path)
            .env("JOB", &spec)
            .env("OUT", format!("s3://{bucket}/slurm"))
            .env("SCRATCH", &scratch)
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .env_remove("JOB_COMPLETION_INDEX");
        for (k, v) in s3.env() {
            c.env(k, v);
        }
        run_ok(&mut c);
    }
    let down = tmp.path().join("slurm");
    s3.download(bucket, "slurm", &down);
    common::s3::assert_equal_to_local(&local, &down, &[0, 1]);
    assert_eq!(std::fs::read_dir(&scratch).unwrap().count(), 0);
}

#[test]
fn the_dockerfile_builds_with_the_readme_command() {
    let dockerfile = std::fs::read_to_string(docker("Dockerfile")).unwrap();
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let builds: Vec<&str> = dockerfile
        .lines()
        .filter_map(|l| l.strip_prefix("RUN cargo "))
        .collect();
    assert_eq!(builds, ["build --release --locked"]);
    assert!(readme.contains("cargo build --release --locked"));
    assert!(dockerfile.contains("mesa-vulkan-drivers libvulkan1"));
    // HTTPS object stores (`--out s3://...`): the system's CA certificates, which reqwest's rustls reads.
    assert!(dockerfile.contains(" ca-certificates "));
}
