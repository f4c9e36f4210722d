//! `assets fetch` end to end: the real binary against a local HTTP server (GET and `Range`) that serves
//! the fixture JSON of tests/fixtures/asset_apis/ rewritten to point at itself, small generated HDRI
//! payloads and material zips built here in ambientCG's naming.

use md5::Md5;
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const USER_AGENT: &str = concat!("vapo-synth/", env!("CARGO_PKG_VERSION"), " (+assets fetch)");

/// One request the server saw.
#[derive(Debug, Clone)]
struct Seen {
    path: String,
    range: Option<String>,
    user_agent: Option<String>,
}

/// A thread serving `routes` (path without query -> body) on a loopback port, one connection at a time.
struct Server {
    addr: SocketAddr,
    routes: Arc<Mutex<BTreeMap<String, Vec<u8>>>>,
    seen: Arc<Mutex<Vec<Seen>>>,
}

impl Server {
    fn start() -> Server {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let routes = Arc::new(Mutex::new(BTreeMap::new()));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (r, s) = (routes.clone(), seen.clone());
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(stream) = stream else { continue };
                let _ = handle(stream, &r, &s);
            }
        });
        Server { addr, routes, seen }
    }

    fn base(&self) -> String {
        format!("http://{}", self.addr)
    }

    fn serve(&self, path: &str, body: Vec<u8>) {
        self.routes.lock().unwrap().insert(path.to_string(), body);
    }

    fn seen(&self) -> Vec<Seen> {
        self.seen.lock().unwrap().clone()
    }

    fn forget(&self) {
        self.seen.lock().unwrap().clear();
    }
}

fn handle(
    stream: TcpStream,
    routes: &Mutex<BTreeMap<String, Vec<u8>>>,
    seen: &Mutex<Vec<Seen>>,
) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(10)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let target = line.split_whitespace().nth(1).unwrap_or("/").to_string();
    let (mut range, mut user_agent) = (None, None);
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h == "\r\n" || h == "\n" {
            break;
        }
        if let Some((k, v)) = h.split_once(':') {
            match k.trim().to_ascii_lowercase().as_str() {
                "range" => range = Some(v.trim().to_string()),
                "user-agent" => user_agent = Some(v.trim().to_string()),
                _ => {}
            }
        }
    }
    let path = target.split('?').next().unwrap_or("").to_string();
    seen.lock().unwrap().push(Seen {
        path: path.clone(),
        range: range.clone(),
        user_agent,
    });
    let body = routes.lock().unwrap().get(&path).cloned();
    let mut out = stream;
    let Some(body) = body else {
        return write!(
            out,
            "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
        );
    };
    let start = range
        .as_deref()
        .and_then(|r| r.strip_prefix("bytes="))
        .and_then(|r| r.strip_suffix('-'))
        .and_then(|n| n.parse::<usize>().ok());
    match start {
        Some(n) if n >= body.len() => write!(
            out,
            "HTTP/1.1 416 Range Not Satisfiable\r\nContent-Range: bytes */{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
            body.len()
        ),
        Some(n) => {
            write!(
                out,
                "HTTP/1.1 206 Partial Content\r\nContent-Range: bytes {n}-{}/{}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len() - 1,
                body.len(),
                body.len() - n
            )?;
            out.write_all(&body[n..])
        }
        None => {
            write!(
                out,
                "HTTP/1.1 200 OK\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len()
            )?;
            out.write_all(&body)
        }
    }
}

fn fixture(name: &str) -> Value {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/asset_apis")
        .join(name);
    serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
}

/// Deterministic bytes (a small LCG), `head` first.
fn payload(head: &[u8], len: usize, seed: u32) -> Vec<u8> {
    let mut v = head.to_vec();
    let mut x = seed.wrapping_mul(2654435761).wrapping_add(1);
    while v.len() < len {
        x = x.wrapping_mul(1664525).wrapping_add(1013904223);
        v.push((x >> 24) as u8 & 0x3f);
    }
    v
}

fn md5_hex(b: &[u8]) -> String {
    hex(&Md5::digest(b))
}

fn sha256_hex(b: &[u8]) -> String {
    hex(&Sha256::digest(b))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// A material set's zip in ambientCG's naming (deflated), with `extra` entries appended.
fn material_zip(id: &str, extra: &[(&str, &[u8])]) -> (Vec<u8>, BTreeMap<String, Vec<u8>>) {
    let mut files = BTreeMap::new();
    files.insert(format!("{id}.png"), payload(b"\x89PNG\r\n\x1a\n", 3000, 1));
    for (i, map) in ["Color", "NormalGL", "Roughness", "AmbientOcclusion"]
        .iter()
        .enumerate()
    {
        files.insert(
            format!("{id}_1K-JPG_{map}.jpg"),
            payload(b"\xff\xd8\xff\xe0", 20_000 + 1000 * i, i as u32 + 7),
        );
    }
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, bytes) in files
        .iter()
        .map(|(n, b)| (n.as_str(), b.as_slice()))
        .chain(extra.iter().copied())
    {
        w.start_file(name, opts).unwrap();
        w.write_all(bytes).unwrap();
    }
    (w.finish().unwrap().into_inner(), files)
}

/// What the server offers: HDRI payloads by id (with the format chosen) and material sets by id.
struct World {
    server: Server,
    hdris: BTreeMap<String, (String, Vec<u8>)>,
    materials: BTreeMap<String, BTreeMap<String, Vec<u8>>>,
}

/// Serves the fixtures: `abandoned_bakery` offers a 1k exr and hdr, `aerodynamics_workshop` no 1k,
/// `alps_field` only a 1k hdr; `Bricks001` is a clean set, `Fabric004` has `fabric_extra` entries.
fn world(fabric_extra: &[(&str, &[u8])]) -> World {
    let server = Server::start();
    let base = server.base();
    server.serve(
        "/ph/assets",
        serde_json::to_vec(&fixture("polyhaven_assets_hdris.json")).unwrap(),
    );
    let template = fixture("polyhaven_files_hdri.json");
    let mut hdris = BTreeMap::new();
    for (seed, id) in ["abandoned_bakery", "aerodynamics_workshop", "alps_field"]
        .into_iter()
        .enumerate()
    {
        let text = serde_json::to_string(&template)
            .unwrap()
            .replace("abandoned_bakery", id)
            .replace("https://dl.polyhaven.org", &format!("{base}/dl"));
        let mut tree: Value = serde_json::from_str(&text).unwrap();
        match id {
            "aerodynamics_workshop" => {
                tree["hdri"].as_object_mut().unwrap().remove("1k");
            }
            "alps_field" => {
                tree["hdri"]["1k"].as_object_mut().unwrap().remove("exr");
            }
            _ => {}
        }
        if let Some(formats) = tree["hdri"].get_mut("1k").and_then(Value::as_object_mut) {
            let format = if formats.contains_key("exr") {
                "exr"
            } else {
                "hdr"
            };
            for (f, entry) in formats.iter_mut() {
                let bytes = if f == "exr" {
                    payload(b"v/1\x01\x02\x00\x00\x00", 200_000, seed as u32)
                } else {
                    payload(
                        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n",
                        90_000,
                        seed as u32 + 50,
                    )
                };
                entry["md5"] = Value::from(md5_hex(&bytes));
                entry["size"] = Value::from(bytes.len());
                let url = entry["url"].as_str().unwrap().to_string();
                server.serve(url.strip_prefix(&base).unwrap(), bytes.clone());
                if f == format {
                    hdris.insert(id.to_string(), (format.to_string(), bytes));
                }
            }
        }
        server.serve(
            &format!("/ph/files/{id}"),
            serde_json::to_vec(&tree).unwrap(),
        );
    }
    let text = serde_json::to_string(&fixture("ambientcg_full_json_materials.json"))
        .unwrap()
        .replace(
            "https://ambientcg.com/get?file=",
            &format!("{base}/acg-dl/"),
        );
    let mut listing: Value = serde_json::from_str(&text).unwrap();
    let mut materials = BTreeMap::new();
    for asset in listing["foundAssets"].as_array_mut().unwrap() {
        let id = asset["assetId"].as_str().unwrap().to_string();
        let extra = if id == "Fabric004" { fabric_extra } else { &[] };
        let (zip, files) = material_zip(&id, extra);
        let downloads = asset["downloadFolders"]["default"]["downloadFiletypeCategories"]["zip"]
            ["downloads"]
            .as_array_mut()
            .unwrap();
        for d in downloads.iter_mut().filter(|d| d["attribute"] == "1K-JPG") {
            d["size"] = Value::from(zip.len());
            let url = d["downloadLink"].as_str().unwrap().to_string();
            server.serve(url.strip_prefix(&base).unwrap(), zip.clone());
        }
        materials.insert(id, files);
    }
    server.serve("/acg/full_json", serde_json::to_vec(&listing).unwrap());
    World {
        server,
        hdris,
        materials,
    }
}

fn fetch(w: &World, out: &Path, args: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_vapo-synth"));
    cmd.args(["assets", "fetch"])
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--polyhaven-api")
        .arg(format!("{}/ph", w.server.base()))
        .arg("--ambientcg-api")
        .arg(format!("{}/acg", w.server.base()));
    for v in [
        "HTTP_PROXY",
        "http_proxy",
        "HTTPS_PROXY",
        "https_proxy",
        "ALL_PROXY",
        "all_proxy",
    ] {
        cmd.env_remove(v);
    }
    cmd.output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Files under `dir` whose name ends with `suffix` (recursively).
fn files_ending(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            if p.to_string_lossy().ends_with(suffix) {
                found.push(p);
            }
        }
    }
    found
}

fn is_download(path: &str) -> bool {
    path.starts_with("/dl/") || path.starts_with("/acg-dl/")
}

#[test]
fn a_full_fetch_verifies_every_file_and_records_its_sha256() {
    let w = world(&[]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let o = fetch(
        &w,
        &out,
        &["--hdri", "2", "--materials", "1", "--resolution", "1k"],
    );
    assert!(o.status.success(), "{}", text(&o));
    // The first two HDRIs by id that offer 1k: the exr where there is one, else the hdr.
    assert_eq!(
        std::fs::read(out.join("hdri/abandoned_bakery.exr")).unwrap(),
        w.hdris["abandoned_bakery"].1
    );
    assert_eq!(
        std::fs::read(out.join("hdri/alps_field.hdr")).unwrap(),
        w.hdris["alps_field"].1
    );
    let mut hdri_names: Vec<_> = std::fs::read_dir(out.join("hdri"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    hdri_names.sort();
    assert_eq!(hdri_names, ["abandoned_bakery.exr", "alps_field.hdr"]);
    // The first material with a 1K-JPG zip, unpacked with ambientCG's names.
    for (name, bytes) in &w.materials["Bricks001"] {
        assert_eq!(
            &std::fs::read(out.join("materials/Bricks001").join(name)).unwrap(),
            bytes,
            "{name}"
        );
    }
    assert!(out
        .join("materials/Bricks001/Bricks001_1K-JPG_NormalGL.jpg")
        .is_file());
    assert!(!out.join("materials/Fabric004").exists());
    assert!(files_ending(&out, ".part").is_empty());
    assert!(files_ending(&out, ".unpacking").is_empty());
    // The manifest lists every file with its sha256, source URL and licence.
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let files = manifest["files"].as_array().unwrap();
    assert_eq!(
        files.len(),
        2 + w.materials["Bricks001"].len(),
        "{manifest:#}"
    );
    let sums = std::fs::read_to_string(out.join("SHA256SUMS")).unwrap();
    for f in files {
        let path = f["path"].as_str().unwrap();
        let bytes = std::fs::read(out.join(path)).unwrap();
        assert_eq!(f["sha256"], sha256_hex(&bytes), "{path}");
        assert_eq!(f["size"], bytes.len(), "{path}");
        assert_eq!(f["license"], "CC0-1.0", "{path}");
        let url = f["url"].as_str().unwrap();
        assert!(url.starts_with(&w.server.base()), "{url}");
        assert!(
            sums.contains(&format!("{}  {path}\n", sha256_hex(&bytes))),
            "{sums}"
        );
        if path.starts_with("hdri/") {
            assert_eq!(f["source"], "polyhaven");
            assert_eq!(f["md5"], md5_hex(&bytes), "{path}");
        } else {
            assert_eq!(f["source"], "ambientcg");
            assert_eq!(f["asset"], "Bricks001");
            assert!(url.ends_with("/acg-dl/Bricks001_1K-JPG.zip"), "{url}");
        }
    }
    // Every request named the tool; the material zip came from its downloadLink.
    let seen = w.server.seen();
    assert!(
        seen.iter()
            .all(|s| s.user_agent.as_deref() == Some(USER_AGENT)),
        "{seen:?}"
    );
    assert!(seen
        .iter()
        .any(|s| s.path == "/acg-dl/Bricks001_1K-JPG.zip"));
    assert!(seen.iter().all(|s| s.range.is_none()), "{seen:?}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("aerodynamics_workshop: no 1k"), "{stdout}");
}

#[test]
fn a_rerun_with_complete_files_downloads_nothing_and_says_so() {
    let w = world(&[]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let first = fetch(&w, &out, &["--hdri", "2", "--materials", "1"]);
    assert!(first.status.success(), "{}", text(&first));
    let manifest = std::fs::read(out.join("manifest.json")).unwrap();
    w.server.forget();
    let again = fetch(&w, &out, &["--hdri", "2", "--materials", "1"]);
    assert!(again.status.success(), "{}", text(&again));
    let downloads: Vec<_> = w
        .server
        .seen()
        .into_iter()
        .filter(|s| is_download(&s.path))
        .collect();
    assert!(downloads.is_empty(), "{downloads:?}");
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(stdout.contains("nothing to download"), "{stdout}");
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), manifest);
    // A set whose file was damaged is fetched again.
    std::fs::write(
        out.join("materials/Bricks001/Bricks001_1K-JPG_Color.jpg"),
        b"damaged",
    )
    .unwrap();
    w.server.forget();
    let repair = fetch(&w, &out, &["--hdri", "2", "--materials", "1"]);
    assert!(repair.status.success(), "{}", text(&repair));
    let paths: Vec<_> = w
        .server
        .seen()
        .into_iter()
        .filter(|s| is_download(&s.path))
        .map(|s| s.path)
        .collect();
    assert_eq!(paths, ["/acg-dl/Bricks001_1K-JPG.zip"]);
    assert_eq!(
        std::fs::read(out.join("materials/Bricks001/Bricks001_1K-JPG_Color.jpg")).unwrap(),
        w.materials["Bricks001"]["Bricks001_1K-JPG_Color.jpg"]
    );
}

#[test]
fn a_checksum_mismatch_names_the_file_and_leaves_nothing() {
    let w = world(&[]);
    // Same length, one byte different: the md5 the files tree publishes no longer matches.
    let (_, good) = w.hdris["abandoned_bakery"].clone();
    let mut bad = good.clone();
    bad[1000] ^= 0x40;
    w.server.serve(
        "/dl/file/ph-assets/HDRIs/exr/1k/abandoned_bakery_1k.exr",
        bad.clone(),
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let o = fetch(&w, &out, &["--hdri", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("hdri/abandoned_bakery.exr"), "{stderr}");
    assert!(
        stderr.contains(&md5_hex(&bad)) && stderr.contains(&md5_hex(&good)),
        "{stderr}"
    );
    assert!(stderr.contains("1 of 1 asset(s) failed"), "{stderr}");
    assert!(!out.join("hdri/abandoned_bakery.exr").exists());
    assert!(files_ending(&out, ".part").is_empty());
}

#[test]
fn a_partial_download_is_resumed_with_a_range_request() {
    let w = world(&[]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let (_, bytes) = w.hdris["abandoned_bakery"].clone();
    std::fs::create_dir_all(out.join("hdri")).unwrap();
    std::fs::write(
        out.join("hdri/abandoned_bakery.exr.part"),
        &bytes[..100_000],
    )
    .unwrap();
    let o = fetch(&w, &out, &["--hdri", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let asked: Vec<_> = w
        .server
        .seen()
        .into_iter()
        .filter(|s| s.path.ends_with("abandoned_bakery_1k.exr"))
        .collect();
    assert_eq!(asked.len(), 1, "{asked:?}");
    assert_eq!(asked[0].range.as_deref(), Some("bytes=100000-"));
    assert_eq!(
        std::fs::read(out.join("hdri/abandoned_bakery.exr")).unwrap(),
        bytes
    );
    assert!(!out.join("hdri/abandoned_bakery.exr.part").exists());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!(
            "downloaded {} of {}",
            bytes.len() - 100_000,
            bytes.len()
        )),
        "{stdout}"
    );
    assert!(stdout.contains("resumed"), "{stdout}");
}

#[test]
fn a_zip_entry_outside_the_set_is_refused() {
    let w = world(&[("../evil.txt", b"escaped")]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let o = fetch(&w, &out, &["--materials", "2"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("../evil.txt") && stderr.contains("Fabric004"),
        "{stderr}"
    );
    assert!(!out.join("materials/Fabric004").exists());
    assert!(!out.join("evil.txt").exists() && !tmp.path().join("evil.txt").exists());
    assert!(files_ending(&out, ".part").is_empty());
    assert!(files_ending(&out, ".unpacking").is_empty());
    // The other set is complete.
    assert!(out
        .join("materials/Bricks001/Bricks001_1K-JPG_Color.jpg")
        .is_file());
}
