//! The accept loop of `serve`: HTTP/1.1 connections served by hyper with a header-read timeout (a client
//! that sends its request line and headers too slowly is disconnected), a body-read timeout on every
//! request (slow bodies answer 408), and a graceful shutdown that lets requests in flight finish.

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::time::Duration;

/// Timeouts of the accept loop.
#[derive(Debug, Clone, Copy)]
pub struct ListenTimeouts {
    /// Longest time to receive a request's line and headers.
    pub headers: Duration,
    /// Longest pause between pieces of a request body (408 beyond).
    pub body: Duration,
    /// Longest time requests in flight get at shutdown.
    pub drain: Duration,
}

/// Serves `app` on `listener` until `shutdown` resolves, then waits up to `timeouts.drain` for the
/// connections in flight.
pub async fn serve_until(
    listener: tokio::net::TcpListener,
    app: Router,
    timeouts: ListenTimeouts,
    shutdown: impl std::future::Future<Output = ()>,
) -> std::io::Result<()> {
    let app = app.layer(tower_http::timeout::RequestBodyTimeoutLayer::new(
        timeouts.body,
    ));
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(timeouts.headers)
        .keep_alive(true);
    tokio::pin!(shutdown);
    loop {
        let (stream, _peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(c) => c,
                // Out of file descriptors and the like: wait a little instead of spinning.
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let service = TowerToHyperService::new(app.clone());
        let conn = builder.serve_connection(TokioIo::new(stream), service);
        let conn = graceful.watch(conn);
        tokio::spawn(async move {
            let _ = conn.await;
        });
    }
    drop(listener);
    let _ = tokio::time::timeout(timeouts.drain, graceful.shutdown()).await;
    Ok(())
}
