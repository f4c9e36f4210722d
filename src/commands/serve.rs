//! `serve`: the HTTP job API ([`crate::server`] over [`crate::service`]) from a data folder.
//!
//! Without tokens (--tokens FILE or VAPO_TOKENS=a,b) it binds loopback addresses only.

use crate::commands::error::{CommandError, Result};
use crate::server::listen::{serve_until, ListenTimeouts};
use crate::server::openapi;
use crate::server::{router, AppState, HttpMetrics};
use crate::service::{Service, ServiceConfig};
use crate::util::bounded_file::read_regular_text;
use crate::util::read_limits::ReadLimits;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The format of `serve`'s log lines.
#[derive(clap::ValueEnum, Clone, Copy, PartialEq, Eq, Debug)]
pub enum LogFormat {
    Text,
    Json,
}

/// The arguments of `serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Database (vapo.sqlite) and job outputs (jobs/{id}/).
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Folders specs may read models, cameras, HDR maps and backgrounds from (repeatable);
    /// relative spec paths resolve against the first.
    #[arg(long = "models-root")]
    models_roots: Vec<PathBuf>,
    /// A file of bearer tokens, one per line.
    #[arg(long = "tokens")]
    tokens_file: Option<PathBuf>,
    /// Largest request body in bytes.
    #[arg(long, default_value_t = 1 << 20)]
    max_body: usize,
    /// Largest object upload (POST /v1/objects) in bytes.
    #[arg(long, default_value_t = 256 << 20)]
    max_upload: usize,
    /// Most images per job.
    #[arg(long, default_value_t = 1_000_000)]
    max_images: u64,
    /// Largest image in pixels (width x height).
    #[arg(long, default_value_t = 4096 * 4096)]
    max_pixels: u64,
    /// Most path-traced work per image: `render.samples` x width x height (default: 256 samples of a
    /// 640 x 480 image).
    #[arg(long, default_value_t = 256 * 640 * 480)]
    max_path_work: u64,
    /// Free space (MiB) the data folder keeps: uploads and jobs are refused (507) below it.
    #[arg(long, default_value_t = 1024)]
    min_free_mb: u64,
    /// Most uploads checked at once (429 beyond).
    #[arg(long, default_value_t = 2)]
    max_concurrent_uploads: usize,
    /// Most visibility reports computed at once (429 beyond).
    #[arg(long, default_value_t = 1)]
    max_concurrent_reports: usize,
    /// Seconds a client has to send a request's line and headers, and between pieces of a body.
    #[arg(long, default_value_t = 30)]
    request_timeout_s: u64,
    /// Log lines on stderr: `text` for people, `json` (one object per line) for log collectors.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

/// `serve`: tokens, loopback rule, the data-folder lock, the worker thread, then the HTTP server until
/// SIGINT or SIGTERM (stop accepting, stop the running job at its next image and requeue it, exit 0).
pub fn run(a: ServeArgs, limits: ReadLimits) -> Result<()> {
    init_logs(a.log_format);
    let tokens = read_tokens(a.tokens_file.as_deref())?;
    let addr = a.addr;
    if tokens.is_empty() && !addr.ip().is_loopback() {
        return Err(CommandError::invalid(format!(
            "refusing to serve {addr} without authentication: give --tokens FILE or VAPO_TOKENS, or bind \
             a loopback address (127.0.0.1)"
        )));
    }
    let service = Service::open(ServiceConfig {
        data: a.data.clone(),
        model_roots: a.models_roots.clone(),
        max_images: a.max_images,
        max_pixels: a.max_pixels,
        max_path_work: a.max_path_work,
        limits,
        min_free_bytes: a.min_free_mb << 20,
        max_concurrent_uploads: a.max_concurrent_uploads,
        max_concurrent_reports: a.max_concurrent_reports,
    })?;
    let worker = service.clone();
    let worker_thread = std::thread::Builder::new()
        .name("vapo-worker".into())
        .spawn(move || worker.run_worker())
        .map_err(|e| CommandError::System {
            action: "starting the worker thread",
            error: e,
        })?;
    let document = openapi::document(&openapi::DocumentLimits {
        max_images: a.max_images,
        max_pixels: a.max_pixels,
        max_path_work: a.max_path_work,
        oidn: crate::render::oidn::library().is_ok(),
        max_body: a.max_body,
        max_upload: a.max_upload,
    });
    let state = AppState {
        service: service.clone(),
        tokens: Arc::new(tokens),
        metrics: Arc::new(HttpMetrics::default()),
        openapi: document.to_string().into(),
    };
    let served = serve_http(&a, state);
    service.shutdown();
    let _ = worker_thread.join();
    served
}

/// Log lines on stderr, as text or JSON.
fn init_logs(format: LogFormat) {
    let logs = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false);
    match format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().flatten_event(true).init(),
    }
}

/// The bearer tokens: the file's lines (it must hold one) and `VAPO_TOKENS` (comma-separated).
fn read_tokens(file: Option<&Path>) -> Result<Vec<String>> {
    let mut tokens: Vec<String> = Vec::new();
    if let Some(f) = file {
        let text = read_regular_text(f)
            .map_err(|e| CommandError::argument("--tokens", format!("{}: {e}", f.display())))?;
        tokens.extend(
            text.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(String::from),
        );
        if tokens.is_empty() {
            return Err(CommandError::argument(
                "--tokens",
                format!("{}: no tokens in the file", f.display()),
            ));
        }
    }
    if let Ok(v) = std::env::var("VAPO_TOKENS") {
        tokens.extend(
            v.split(',')
                .map(str::trim)
                .filter(|t| !t.is_empty())
                .map(String::from),
        );
    }
    Ok(tokens)
}

/// The HTTP server on its own runtime until SIGINT or SIGTERM.
fn serve_http(a: &ServeArgs, state: AppState) -> Result<()> {
    let system = |action: &'static str| move |error| CommandError::System { action, error };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(system("starting the HTTP runtime"))?;
    let t = std::time::Duration::from_secs(a.request_timeout_s.max(1));
    let timeouts = ListenTimeouts {
        headers: t,
        body: t,
        drain: std::time::Duration::from_secs(10),
    };
    let (addr, max_body, max_upload) = (a.addr, a.max_body, a.max_upload);
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|error| CommandError::Bind { addr, error })?;
        let local = listener
            .local_addr()
            .map_err(|error| CommandError::Bind { addr, error })?;
        eprintln!("listening on http://{local}");
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .map_err(system("installing the SIGTERM handler"))?;
        let shutdown = async move {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            tracing::info!("shutting down: the running job stops at its next image");
        };
        let app = router(state, max_body, max_upload);
        serve_until(listener, app, timeouts, shutdown)
            .await
            .map_err(system("serving HTTP"))
    })
}
