//! The HTTP/1.1 connection layer, under the routes: accepting within
//! [`Limits::max_connections`], reading and checking each request head itself (a deadline,
//! sizes, framing) so that every refusal is the service's JSON error body, then handing
//! exactly that one request to hyper; and stopping within [`Limits::shutdown_grace`].
//!
//! Each request on a connection is served by its own short-lived hyper connection over a
//! [`Gate`]: the gate replays the head this layer read and then lets through exactly the
//! declared body, after which it reads as the end of the stream. hyper then answers
//! (keeping `Connection: keep-alive` semantics, since keep-alive is never turned off in
//! hyper) and hands the socket back, and the next head is read and checked here again. So
//! hyper's own head parser only ever sees heads this layer accepted, and hyper's automatic
//! empty-bodied 400 / 414 / 431 answers and its silent close on a header timeout are never
//! what a client gets.
//!
//! A chunked body has no length the gate could count, so a request with one is the last on
//! its connection (its answer says `Connection: close`).

use super::Limits;
use crate::ApiError;
use crate::metrics::{self, Metrics};
use axum::Router;
use axum::body::{Body, Bytes};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::Response;
use hyper::body::Incoming;
use hyper_util::rt::TokioIo;
use std::convert::Infallible;
use std::future::{Future, poll_fn};
use std::io;
use std::pin::{Pin, pin};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll, ready};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};
use tokio::task::JoinSet;
use tower::ServiceExt;

/// Longest request head (request line and header fields), bytes: 431 beyond it.
pub(crate) const MAX_HEAD_BYTES: usize = 32 << 10;
/// Longest request target (the URI), bytes: 414 beyond it.
pub(crate) const MAX_URI_BYTES: usize = 8 << 10;
/// Most header fields in a request: 431 beyond it (hyper's default).
pub(crate) const MAX_HEADERS: usize = 100;
/// hyper's read buffer for one connection (heads are checked here first, so they fit).
const HYPER_BUF_BYTES: usize = 2 * MAX_HEAD_BYTES;
/// After an answer that ends a connection early, how long the rest of what the client
/// sends is read and dropped (so that it reads the answer instead of a reset), at most.
const LINGER: Duration = Duration::from_millis(500);
/// ... and how many bytes.
const LINGER_BYTES: usize = 1 << 20;
/// Connections past `--max-connections` that are answered 503 at once; past these they
/// are closed without an answer.
const OVERFLOW_ANSWERS: usize = 64;

/// The future of one answer (boxed: hyper wants it `Unpin` to hand the socket back).
type Answer = Pin<Box<dyn Future<Output = Result<Response, Infallible>> + Send>>;

/// What the body layer learns about a request from the head this layer read.
#[derive(Clone, Debug)]
pub(crate) struct RequestCtl {
    /// The declared `Content-Length`; `None` for a chunked body.
    pub declared: Option<u64>,
    /// When the head was read: the body deadline counts from here.
    pub head_read: Instant,
    /// Set when the connection must close after this answer (the body was not read to
    /// its end, or the client asked): the answer then says `Connection: close`.
    pub close: Arc<AtomicBool>,
}

/// How the request's body is framed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Framing {
    Length(u64),
    Chunked,
}

/// A checked request head.
#[derive(Debug)]
struct Head {
    /// Its length in the buffer, bytes.
    len: usize,
    framing: Framing,
    /// `Connection: close`, or HTTP/1.0 without `Connection: keep-alive`.
    close_after: bool,
}

/// What reading a head gave.
enum HeadRead {
    Head(Head),
    /// The client closed, or stayed idle past the deadline between requests.
    Closed,
    /// Answer this, then close.
    Refuse(ApiError, &'static str),
}

fn refuse(status: StatusCode, field: Option<&str>, message: impl Into<String>) -> ApiError {
    ApiError::new(status, field, message)
}

/// Checks the bytes read so far: `Ok(None)` while the head is incomplete.
fn check_head(buf: &[u8], max_body: usize) -> Result<Option<Head>, (ApiError, &'static str)> {
    let mut fields = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut fields);
    let n = match req.parse(buf) {
        Ok(httparse::Status::Partial) => {
            let line = buf.iter().position(|&b| b == b'\n').unwrap_or(buf.len());
            if line > MAX_URI_BYTES + 64 {
                return Err((uri_too_long(), "other"));
            }
            if buf.len() > MAX_HEAD_BYTES {
                return Err((head_too_large(), "other"));
            }
            return Ok(None);
        }
        Ok(httparse::Status::Complete(n)) => n,
        Err(httparse::Error::TooManyHeaders) => {
            return Err((
                refuse(
                    StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
                    Some("headers"),
                    format!("more than {MAX_HEADERS} header fields"),
                ),
                "other",
            ));
        }
        Err(e) => {
            return Err((
                refuse(
                    StatusCode::BAD_REQUEST,
                    None,
                    format!("not an HTTP/1.1 request: {e}"),
                ),
                "other",
            ));
        }
    };
    let path = req.path.unwrap_or("");
    if path.len() > MAX_URI_BYTES {
        return Err((uri_too_long(), "other"));
    }
    if n > MAX_HEAD_BYTES {
        return Err((head_too_large(), "other"));
    }
    let route = metrics::route(path.split('?').next().unwrap_or(""));
    let bad =
        |field: &str, m: String| Err((refuse(StatusCode::BAD_REQUEST, Some(field), m), route));
    if path.parse::<axum::http::Uri>().is_err() {
        return Err((
            refuse(
                StatusCode::BAD_REQUEST,
                None,
                "the request target is not a valid URI",
            ),
            route,
        ));
    }
    let http10 = req.version == Some(0);
    let (mut length, mut chunked, mut te) = (None::<u64>, false, false);
    let (mut close, mut keep_alive) = (false, false);
    for f in req.headers.iter() {
        if f.name.eq_ignore_ascii_case("content-length") {
            let v = std::str::from_utf8(f.value).unwrap_or("").trim();
            let parsed = (!v.is_empty() && v.len() <= 19 && v.bytes().all(|b| b.is_ascii_digit()))
                .then(|| v.parse::<u64>().ok())
                .flatten();
            let Some(x) = parsed else {
                return bad(
                    "content-length",
                    format!(
                        "Content-Length must be a non-negative whole number of bytes, got {}",
                        crate::error::quote(v)
                    ),
                );
            };
            if length.is_some_and(|l| l != x) {
                return bad(
                    "content-length",
                    "two different Content-Length fields".into(),
                );
            }
            length = Some(x);
        } else if f.name.eq_ignore_ascii_case("transfer-encoding") {
            te = true;
            let v = std::str::from_utf8(f.value).unwrap_or("");
            chunked = v
                .rsplit(',')
                .next()
                .is_some_and(|last| last.trim().eq_ignore_ascii_case("chunked"));
        } else if f.name.eq_ignore_ascii_case("connection") {
            for t in std::str::from_utf8(f.value).unwrap_or("").split(',') {
                close |= t.trim().eq_ignore_ascii_case("close");
                keep_alive |= t.trim().eq_ignore_ascii_case("keep-alive");
            }
        }
    }
    let framing = if te {
        if length.is_some() {
            return bad(
                "transfer-encoding",
                "both Transfer-Encoding and Content-Length: send one".into(),
            );
        }
        if !chunked || http10 {
            return bad(
                "transfer-encoding",
                "the only transfer coding taken is a final `chunked`, on HTTP/1.1".into(),
            );
        }
        Framing::Chunked
    } else {
        Framing::Length(length.unwrap_or(0))
    };
    if let Framing::Length(l) = framing
        && l > max_body as u64
    {
        return Err((super::too_large(max_body), route));
    }
    Ok(Some(Head {
        len: n,
        framing,
        close_after: close || (http10 && !keep_alive),
    }))
}

fn uri_too_long() -> ApiError {
    refuse(
        StatusCode::URI_TOO_LONG,
        None,
        format!("the request target is longer than {MAX_URI_BYTES} bytes"),
    )
}

fn head_too_large() -> ApiError {
    refuse(
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
        Some("headers"),
        format!("the request head is larger than {MAX_HEAD_BYTES} bytes"),
    )
}

/// Reads into `buf` until it holds a complete, checked head, within `timeout`.
async fn read_head(
    stream: &mut TcpStream,
    buf: &mut Vec<u8>,
    timeout: Duration,
    first: bool,
    max_body: usize,
) -> HeadRead {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        // Blank lines between requests are allowed (RFC 9112 2.2).
        let blank = buf
            .iter()
            .take_while(|&&b| b == b'\r' || b == b'\n')
            .count();
        if blank > 0 {
            buf.drain(..blank);
        }
        if !buf.is_empty() {
            match check_head(buf, max_body) {
                Ok(Some(h)) => return HeadRead::Head(h),
                Ok(None) => {}
                Err((e, route)) => return HeadRead::Refuse(e, route),
            }
        }
        let mut chunk = [0u8; 8192];
        match tokio::time::timeout_at(deadline, read_some(stream, &mut chunk)).await {
            Err(_) if buf.is_empty() && !first => return HeadRead::Closed,
            Err(_) => {
                return HeadRead::Refuse(
                    refuse(
                        StatusCode::REQUEST_TIMEOUT,
                        None,
                        format!(
                            "the request head was not received within {:.1} s (--header-timeout)",
                            timeout.as_secs_f64()
                        ),
                    ),
                    "other",
                );
            }
            Ok(Ok(0) | Err(_)) => return HeadRead::Closed,
            Ok(Ok(n)) => buf.extend_from_slice(&chunk[..n]),
        }
    }
}

/// Reads what the socket has (at most `dst.len()` bytes); 0 at the end of the stream.
async fn read_some(stream: &mut TcpStream, dst: &mut [u8]) -> io::Result<usize> {
    poll_fn(|cx| {
        let mut rb = ReadBuf::new(&mut *dst);
        ready!(Pin::new(&mut *stream).poll_read(cx, &mut rb))?;
        Poll::Ready(Ok(rb.filled().len()))
    })
    .await
}

/// Writes all of `data`.
async fn write_all(stream: &mut TcpStream, mut data: &[u8]) -> io::Result<()> {
    while !data.is_empty() {
        let n = poll_fn(|cx| Pin::new(&mut *stream).poll_write(cx, data)).await?;
        if n == 0 {
            return Err(io::ErrorKind::WriteZero.into());
        }
        data = &data[n..];
    }
    Ok(())
}

/// Writes `e` as a complete answer that closes the connection, then reads and drops what
/// the client still sends for a moment (so that it sees the answer, not a reset).
async fn answer_and_close(mut stream: TcpStream, e: &ApiError) {
    let body = serde_json::to_vec(&e.body()).unwrap_or_default();
    let mut head = format!(
        "HTTP/1.1 {} {}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n",
        e.status.as_u16(),
        e.status.canonical_reason().unwrap_or(""),
        body.len()
    );
    if let Some(s) = e.retry_after {
        head.push_str(&format!("retry-after: {s}\r\n"));
    }
    head.push_str("\r\n");
    head.push_str(std::str::from_utf8(&body).unwrap_or(""));
    let write = write_all(&mut stream, head.as_bytes());
    if matches!(tokio::time::timeout(LINGER, write).await, Ok(Ok(()))) {
        linger(stream).await;
    }
}

/// Closes a connection whose request may not have been read to its end: the write side
/// first, then what the client still sends is read and dropped for a moment (so that it
/// reads the answer instead of a reset).
async fn linger(mut stream: TcpStream) {
    if !matches!(
        tokio::time::timeout(
            LINGER,
            poll_fn(|cx| Pin::new(&mut stream).poll_shutdown(cx))
        )
        .await,
        Ok(Ok(()))
    ) {
        return;
    }
    let drain = async {
        let mut sink = [0u8; 8192];
        let mut seen = 0;
        while seen < LINGER_BYTES {
            match read_some(&mut stream, &mut sink).await {
                Ok(0) | Err(_) => break,
                Ok(n) => seen += n,
            }
        }
    };
    let _ = tokio::time::timeout(LINGER, drain).await;
}

/// The socket as hyper sees it for one request: first the bytes already read (the head
/// and any of the body that came with it), then the rest of the declared body from the
/// socket, then the end of the stream. Writes go straight to the socket.
struct Gate {
    stream: TcpStream,
    prefix: Bytes,
    /// Body bytes still to let through from the socket; `None`: no end (a chunked body).
    left: Option<u64>,
    /// The client closed its side.
    eof: bool,
}

impl AsyncRead for Gate {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if !this.prefix.is_empty() {
            let n = this.prefix.len().min(buf.remaining());
            buf.put_slice(&this.prefix.split_to(n));
            return Poll::Ready(Ok(()));
        }
        let want = match this.left {
            Some(0) => return Poll::Ready(Ok(())),
            Some(l) => usize::try_from(l)
                .unwrap_or(usize::MAX)
                .min(buf.remaining()),
            None => buf.remaining(),
        };
        let dst = buf.initialize_unfilled_to(want);
        let mut sub = ReadBuf::new(dst);
        ready!(Pin::new(&mut this.stream).poll_read(cx, &mut sub))?;
        let n = sub.filled().len();
        buf.advance(n);
        if n == 0 && want > 0 {
            this.eof = true;
        }
        if let Some(l) = &mut this.left {
            *l -= n as u64;
        }
        Poll::Ready(Ok(()))
    }
}

impl AsyncWrite for Gate {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }
}

/// One connection: heads read and checked here, each request served by hyper.
async fn connection(
    mut stream: TcpStream,
    app: Router,
    limits: Arc<Limits>,
    metrics: Arc<Metrics>,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut buf: Vec<u8> = Vec::new();
    let mut first = true;
    loop {
        let t = Instant::now();
        let idle = !first && buf.iter().all(|&b| b == b'\r' || b == b'\n');
        let reading = read_head(
            &mut stream,
            &mut buf,
            limits.header_timeout,
            first,
            limits.max_body_bytes,
        );
        // On shutdown a kept-alive connection waiting for its next request closes at
        // once; a new one, or one whose head has begun, is read and answered within the
        // grace period.
        let read = if !idle {
            reading.await
        } else {
            tokio::select! {
                r = reading => r,
                _ = shutdown.wait_for(|s| *s) => return,
            }
        };
        let head = match read {
            HeadRead::Head(h) => h,
            HeadRead::Closed => return,
            HeadRead::Refuse(e, route) => {
                metrics.record(route, e.status.as_u16(), t.elapsed());
                answer_and_close(stream, &e).await;
                return;
            }
        };
        first = false;
        let ahead = buf.len() - head.len;
        let (take, left, declared) = match head.framing {
            Framing::Length(n) => {
                let with_head = (ahead as u64).min(n);
                (head.len + with_head as usize, Some(n - with_head), Some(n))
            }
            Framing::Chunked => (buf.len(), None, None),
        };
        let rest = buf.split_off(take);
        let prefix = Bytes::from(std::mem::replace(&mut buf, rest));
        let close = Arc::new(AtomicBool::new(
            head.close_after || head.framing == Framing::Chunked,
        ));
        let ctl = RequestCtl {
            declared,
            head_read: Instant::now(),
            close: close.clone(),
        };
        let gate = Gate {
            stream,
            prefix,
            left,
            eof: false,
        };
        let app2 = app.clone();
        let svc = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
            let (app, ctl) = (app2.clone(), ctl.clone());
            Box::pin(async move {
                let mut req = req.map(Body::new);
                req.extensions_mut().insert(ctl.clone());
                let mut r = match app.oneshot(req).await {
                    Ok(r) => r,
                    Err(e) => match e {},
                };
                if ctl.close.load(Ordering::Acquire) {
                    r.headers_mut()
                        .insert(header::CONNECTION, HeaderValue::from_static("close"));
                }
                Ok(r)
            }) as Answer
        });
        let mut conn = hyper::server::conn::http1::Builder::new()
            .half_close(true)
            .keep_alive(true)
            .header_read_timeout(None)
            .max_buf_size(HYPER_BUF_BYTES)
            .max_headers(MAX_HEADERS)
            .serve_connection(TokioIo::new(gate), svc);
        let mut stopping = false;
        let res = {
            let mut stop = pin!(shutdown.wait_for(|s| *s));
            poll_fn(|cx| {
                if !stopping && stop.as_mut().poll(cx).is_ready() {
                    // Finish this answer (it says `Connection: close`), then stop.
                    stopping = true;
                    close.store(true, Ordering::Release);
                    Pin::new(&mut conn).graceful_shutdown();
                }
                conn.poll_without_shutdown(cx)
            })
            .await
        };
        let parts = conn.into_parts();
        let gate = parts.io.into_inner();
        if res.is_err() || gate.eof {
            return;
        }
        if stopping
            || gate.left != Some(0)
            || !gate.prefix.is_empty()
            || close.load(Ordering::Acquire)
        {
            linger(gate.stream).await;
            return;
        }
        if !parts.read_buf.is_empty() {
            let mut next = parts.read_buf.to_vec();
            next.extend_from_slice(&buf);
            buf = next;
        }
        stream = gate.stream;
    }
}

/// Accepts connections until `stop`, then stops: connections idle between requests close
/// at once, requests being received or answered are finished (their answer says
/// `Connection: close`), and whatever is still running after [`Limits::shutdown_grace`]
/// (a client still sending its head or body, a slow request) is dropped.
pub(crate) async fn serve(
    listener: TcpListener,
    app: Router,
    limits: Limits,
    metrics: Arc<Metrics>,
    stop: impl Future<Output = ()>,
) {
    let limits = Arc::new(limits);
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let overflow = Arc::new(Semaphore::new(OVERFLOW_ANSWERS));
    let (shutdown_tx, shutdown_rx) = watch::channel(false);
    let mut tasks = JoinSet::new();
    let mut stop = pin!(stop);
    loop {
        tokio::select! {
            _ = &mut stop => break,
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
            accepted = listener.accept() => {
                let stream = match accepted {
                    Ok((s, _)) => s,
                    Err(_) => {
                        // Out of file descriptors or the like: wait for some to close.
                        tokio::time::sleep(Duration::from_millis(20)).await;
                        continue;
                    }
                };
                let _ = stream.set_nodelay(true);
                match slots.clone().try_acquire_owned() {
                    Ok(slot) => {
                        let (app, limits, metrics, rx) =
                            (app.clone(), limits.clone(), metrics.clone(), shutdown_rx.clone());
                        tasks.spawn(async move {
                            let _slot = slot;
                            connection(stream, app, limits, metrics, rx).await;
                        });
                    }
                    Err(_) => {
                        metrics.record("other", 503, Duration::ZERO);
                        if let Ok(p) = overflow.clone().try_acquire_owned() {
                            let max = limits.max_connections;
                            tasks.spawn(async move {
                                let _p = p;
                                let mut e = refuse(
                                    StatusCode::SERVICE_UNAVAILABLE,
                                    None,
                                    format!("busy: {max} connections are open (--max-connections); retry"),
                                );
                                e.retry_after = Some(1);
                                answer_and_close(stream, &e).await;
                            });
                        }
                    }
                }
            }
        }
    }
    drop(listener);
    let _ = shutdown_tx.send(true);
    let grace = tokio::time::sleep(limits.shutdown_grace);
    let mut grace = pin!(grace);
    loop {
        tokio::select! {
            next = tasks.join_next() => if next.is_none() { break },
            _ = &mut grace => {
                tasks.abort_all();
                while tasks.join_next().await.is_some() {}
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(buf: &[u8]) -> Option<u16> {
        match check_head(buf, 1000) {
            Ok(Some(_)) => None,
            Ok(None) => Some(0),
            Err((e, _)) => Some(e.status.as_u16()),
        }
    }

    #[test]
    fn heads_are_checked_like_hyper_would_but_answered_here() {
        assert_eq!(status(b"GET / HTTP/1.1\r\nHost: a\r\n\r\n"), None);
        assert_eq!(status(b"GET / HTTP/1.1\r\nHost: a\r\n"), Some(0));
        assert_eq!(status(b"\x01\x02 nonsense\r\n\r\n"), Some(400));
        assert_eq!(status(b"GET / HTTP/2.0\r\n\r\n"), Some(400));
        assert_eq!(status(b"GET /a b HTTP/1.1\r\n\r\n"), Some(400));
        assert_eq!(status(b"GET http://[::1 HTTP/1.1\r\n\r\n"), Some(400));
        for cl in ["-1", "abc", "+5", "1e3", "", "99999999999999999999"] {
            let h = format!("POST / HTTP/1.1\r\nContent-Length: {cl}\r\n\r\n");
            assert_eq!(status(h.as_bytes()), Some(400), "{cl}");
        }
        assert_eq!(
            status(b"POST / HTTP/1.1\r\nContent-Length: 5\r\nContent-Length: 6\r\n\r\n"),
            Some(400)
        );
        assert_eq!(
            status(b"POST / HTTP/1.1\r\nContent-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n"),
            Some(400)
        );
        assert_eq!(
            status(b"POST / HTTP/1.1\r\nTransfer-Encoding: gzip\r\n\r\n"),
            Some(400)
        );
        assert_eq!(
            status(b"POST / HTTP/1.1\r\nContent-Length: 1001\r\n\r\n"),
            Some(413)
        );
        let long = format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(MAX_URI_BYTES));
        assert_eq!(status(long.as_bytes()), Some(414));
        let partial = format!("GET /{}", "a".repeat(MAX_URI_BYTES + 100));
        assert_eq!(status(partial.as_bytes()), Some(414));
        let many: String = (0..=MAX_HEADERS).map(|i| format!("X-{i}: y\r\n")).collect();
        assert_eq!(
            status(format!("GET / HTTP/1.1\r\n{many}\r\n").as_bytes()),
            Some(431)
        );
        let big = format!("GET / HTTP/1.1\r\nX-Big: {}", "b".repeat(MAX_HEAD_BYTES));
        assert_eq!(status(big.as_bytes()), Some(431));
        let Ok(Some(h)) = check_head(b"GET / HTTP/1.0\r\n\r\n", 10) else {
            panic!()
        };
        assert!(h.close_after);
        let Ok(Some(h)) = check_head(
            b"POST /v1/pose HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n",
            10,
        ) else {
            panic!()
        };
        assert_eq!(h.framing, Framing::Chunked);
    }
}
