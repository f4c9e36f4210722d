//! Resumable downloads: the bytes go into `NAME.part`; a rerun continues a partial file with a
//! `Range` request; reads are capped by the size the API announced; the caller's check (md5, zip) runs
//! on the complete part, and a part that fails it is removed (and fetched once more from the start when
//! it had been resumed, since the old prefix may be what is wrong).

use crate::assets::fetch::error::{FetchError, IoContext, Result};
use crate::assets::fetch::http::{expect_success, Client, Response};
use crate::util::io_at::IoAt;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs::{File, OpenOptions};
use std::io::{IsTerminal, Read, Write};
use std::path::Path;

/// One file to download.
pub struct Download<'a> {
    pub url: &'a str,
    /// Where the bytes go while they arrive (`NAME.part`).
    pub part: &'a Path,
    /// The file the part becomes (named in errors).
    pub file: &'a Path,
    /// The size the API announced, in bytes.
    pub size: u64,
    /// The progress bar's message.
    pub label: &'a str,
}

/// What a download transferred in this run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Transferred {
    /// Bytes received in this run.
    pub bytes: u64,
    /// Whether it continued a partial file left by an earlier run.
    pub resumed: bool,
}

/// Downloads `d` into its part file and runs `check` on the complete part. A part that fails `check`
/// is removed; when it had been resumed it is fetched once more from the start.
pub fn download_checked(
    client: &Client,
    d: &Download,
    check: &mut dyn FnMut(&Path) -> Result<()>,
) -> Result<Transferred> {
    let mut total = Transferred::default();
    for attempt in 0..2 {
        let got = download(client, d)?;
        total.bytes += got.bytes;
        total.resumed |= got.resumed;
        match check(d.part) {
            Ok(()) => return Ok(total),
            Err(e) => {
                remove_part(d.part)?;
                if !(got.resumed && attempt == 0) {
                    return Err(e);
                }
            }
        }
    }
    unreachable!("the second attempt returns")
}

/// Downloads `d` into its part file until the part holds the announced size.
pub fn download(client: &Client, d: &Download) -> Result<Transferred> {
    let mut restarted = false;
    loop {
        let have = part_len(d.part)?;
        if have > d.size {
            remove_part(d.part)?;
            continue;
        }
        if have == d.size {
            return Ok(Transferred {
                bytes: 0,
                resumed: have > 0,
            });
        }
        let response = client.get_from(d.url, have)?;
        let start = match start_of(d, have, &response) {
            Ok(start) => start,
            // A range the server will not serve as asked (416, or a Content-Range that does not continue
            // the part): start again from byte 0, once.
            Err(FetchError::Range { .. }) if have > 0 && !restarted => {
                remove_part(d.part)?;
                restarted = true;
                continue;
            }
            Err(e) => return Err(e),
        };
        let bytes = receive(d, start, response)?;
        return Ok(Transferred {
            bytes,
            resumed: start > 0,
        });
    }
}

/// Where the response's body starts in the file, from its status and headers.
fn start_of(d: &Download, have: u64, response: &Response) -> Result<u64> {
    let status = response.status().as_u16();
    let range_error = |message: String| FetchError::Range {
        url: d.url.to_string(),
        message,
    };
    let start = match status {
        206 => {
            let header = response
                .headers()
                .get("content-range")
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            let (first, total) = parse_content_range(header)
                .ok_or_else(|| range_error(format!("206 with Content-Range {header:?}")))?;
            if first != have || total.is_some_and(|t| t != d.size) {
                return Err(range_error(format!(
                    "asked for bytes {have}- of {}, got Content-Range {header:?}",
                    d.size
                )));
            }
            have
        }
        416 => return Err(range_error(format!("416 for bytes {have}- of {}", d.size))),
        _ => {
            expect_success(d.url, response)?;
            0
        }
    };
    if let Some(length) = content_length(response) {
        if start + length != d.size {
            // The server's own length contradicts the announced size: not worth receiving.
            if start == 0 {
                remove_part(d.part)?;
            }
            return Err(FetchError::Size {
                file: d.file.to_path_buf(),
                url: d.url.to_string(),
                expected: d.size,
                actual: start + length,
            });
        }
    }
    Ok(start)
}

/// Writes the body into the part from `start` on, at most up to the announced size; returns the bytes
/// received. A body that stops short keeps the part for a rerun; one that runs over removes it.
fn receive(d: &Download, start: u64, response: Response) -> Result<u64> {
    let mut file = if start > 0 {
        OpenOptions::new().append(true).open(d.part)
    } else {
        File::create(d.part)
    }
    .at("writing", d.part)?;
    let bar = progress_bar(d, start);
    let remaining = d.size - start;
    // One byte over the announced size is enough to know the body is too long.
    let mut body = response.into_body().into_reader().take(remaining + 1);
    let mut buf = vec![0u8; 64 * 1024];
    let mut received = 0u64;
    let read_error = loop {
        let n = match body.read(&mut buf) {
            Ok(0) => break None,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => break Some(e),
        };
        if received + n as u64 > remaining {
            drop(file);
            bar.finish_and_clear();
            remove_part(d.part)?;
            return Err(FetchError::TooLarge {
                url: d.url.to_string(),
                limit: d.size,
                what: "the size the API announced",
            });
        }
        file.write_all(&buf[..n]).at("writing", d.part)?;
        received += n as u64;
        bar.inc(n as u64);
    };
    bar.finish_and_clear();
    file.sync_data().at("writing", d.part)?;
    drop(file);
    if let Some(e) = read_error {
        return Err(FetchError::Http {
            url: d.url.to_string(),
            message: format!(
                "{e} after {} of {} bytes (rerun to resume {})",
                start + received,
                d.size,
                d.part.display()
            ),
        });
    }
    if start + received < d.size {
        return Err(FetchError::Truncated {
            url: d.url.to_string(),
            part: d.part.to_path_buf(),
            got: start + received,
            expected: d.size,
        });
    }
    Ok(received)
}

/// A byte bar on a terminal, hidden otherwise.
fn progress_bar(d: &Download, start: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(d.size);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg:32!} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(d.label.to_string());
    bar.set_position(start);
    bar
}

/// `bytes FIRST-LAST/TOTAL` (TOTAL may be `*`): FIRST and TOTAL.
fn parse_content_range(v: &str) -> Option<(u64, Option<u64>)> {
    let rest = v.trim().strip_prefix("bytes")?.trim_start();
    let (range, total) = rest.split_once('/')?;
    let (first, last) = range.split_once('-')?;
    let first: u64 = first.trim().parse().ok()?;
    let last: u64 = last.trim().parse().ok()?;
    if last < first {
        return None;
    }
    let total = match total.trim() {
        "*" => None,
        t => Some(t.parse().ok()?),
    };
    Some((first, total))
}

fn content_length(response: &Response) -> Option<u64> {
    response
        .headers()
        .get("content-length")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse().ok())
}

fn part_len(part: &Path) -> Result<u64> {
    match std::fs::metadata(part) {
        Ok(m) if m.is_file() => Ok(m.len()),
        Ok(_) => Err(FetchError::Io(IoAt::new(
            "using",
            part.to_path_buf(),
            std::io::Error::other("not a regular file"),
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
        Err(e) => Err(FetchError::Io(IoAt::new("reading", part.to_path_buf(), e))),
    }
}

/// Removes a part file; absent is fine.
pub fn remove_part(part: &Path) -> Result<()> {
    match std::fs::remove_file(part) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(FetchError::Io(IoAt::new("removing", part.to_path_buf(), e)))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_ranges_parse_or_refuse() {
        assert_eq!(
            parse_content_range("bytes 10-99/100"),
            Some((10, Some(100)))
        );
        assert_eq!(parse_content_range("bytes 0-0/*"), Some((0, None)));
        assert_eq!(parse_content_range("bytes 9-3/100"), None);
        assert_eq!(parse_content_range("items 0-1/2"), None);
        assert_eq!(parse_content_range(""), None);
    }
}
