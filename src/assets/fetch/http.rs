//! The HTTP client of `assets fetch`: one blocking `ureq` agent (rustls with the ring provider, the
//! webpki roots), a `User-Agent` that names the tool and its version, JSON bodies read under a cap and
//! parsed with the path of a field at fault, and GETs that may start at an offset (`Range`).

use crate::assets::fetch::error::{FetchError, Result};
use crate::util::json_request::parse_json_request;
use serde::de::DeserializeOwned;
use std::time::Duration;

/// `vapo-synth/<version> (+assets fetch)`, sent with every request (Poly Haven asks API users for a
/// unique User-Agent).
pub const USER_AGENT: &str = concat!("vapo-synth/", env!("CARGO_PKG_VERSION"), " (+assets fetch)");

/// A response whose body has not been read yet.
pub type Response = ureq::http::Response<ureq::Body>;

/// The agent and the cap on JSON bodies.
pub struct Client {
    agent: ureq::Agent,
    json_limit: u64,
}

impl Client {
    /// An agent with bounded waits: 30 s to connect, 60 s for the response head and for each read.
    pub fn new(json_limit: u64) -> Self {
        // The process-wide rustls provider: ring, a small build (aws-lc-rs, ureq's default, needs a
        // large C build). rustls deprecates it only for lacking post-quantum key exchange, which public
        // CC0 files checked against published digests do not need. A provider installed before is kept.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        let config = ureq::Agent::config_builder()
            .user_agent(USER_AGENT)
            .http_status_as_error(false)
            .max_redirects(8)
            .timeout_connect(Some(Duration::from_secs(30)))
            .timeout_recv_response(Some(Duration::from_secs(60)))
            .timeout_per_read(Some(Duration::from_secs(60)))
            .build();
        Client {
            agent: config.into(),
            json_limit,
        }
    }

    /// GETs `url` and parses its JSON body (at most the JSON cap) into a `T`.
    pub fn get_json<T: DeserializeOwned>(&self, url: &str) -> Result<T> {
        let mut response = self
            .agent
            .get(url)
            .header("Accept", "application/json")
            .call()
            .map_err(|e| transport(url, e))?;
        expect_success(url, &response)?;
        let bytes = response
            .body_mut()
            .with_config()
            .limit(self.json_limit)
            .read_to_vec()
            .map_err(|e| match e {
                ureq::Error::BodyExceedsLimit(_) => FetchError::TooLarge {
                    url: url.to_string(),
                    limit: self.json_limit,
                    what: "JSON cap",
                },
                e => transport(url, e),
            })?;
        parse_json_request(&bytes).map_err(|e| FetchError::Json {
            url: url.to_string(),
            path: e.path,
            message: e.message,
        })
    }

    /// GETs `url`, from byte `offset` on when it is not 0 (`Range: bytes=offset-`). The status is the
    /// caller's to check: 200, 206 and 416 mean different things to a resumed download.
    pub fn get_from(&self, url: &str, offset: u64) -> Result<Response> {
        let mut request = self.agent.get(url);
        if offset > 0 {
            request = request.header("Range", format!("bytes={offset}-"));
        }
        request.call().map_err(|e| transport(url, e))
    }
}

/// A transport error, naming the URL.
pub fn transport(url: &str, e: impl std::fmt::Display) -> FetchError {
    FetchError::Http {
        url: url.to_string(),
        message: e.to_string(),
    }
}

/// Refuses a status that is not 2xx.
pub fn expect_success(url: &str, response: &Response) -> Result<()> {
    let status = response.status();
    if status.is_success() {
        Ok(())
    } else {
        Err(FetchError::Status {
            url: url.to_string(),
            status: status.as_u16(),
        })
    }
}

/// Refuses anything but an http(s) URL (the APIs' file URLs are written into requests as given).
pub fn is_http_url(url: &str) -> bool {
    (url.starts_with("https://") || url.starts_with("http://"))
        && !url.chars().any(|c| c.is_whitespace() || c.is_control())
}
