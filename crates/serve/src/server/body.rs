//! Reading request bodies: within a deadline ([`Limits::body_timeout`]), within
//! `--max-body`, and within one budget of bytes buffered across all connections
//! ([`Limits::max_buffered_bytes`]), into buffers that go back to the operating system
//! when the request ends.
//!
//! Every route's body is read here, before the route runs; the route gets it whole. A
//! body of 1 MiB or more is read into its own anonymous memory map, which is unmapped
//! when the request is done (or the client goes away): glibc's allocator would keep a
//! heap buffer's pages after a burst of large requests, so the process's memory would
//! stay at the burst's peak.

use super::AppState;
use super::conn::RequestCtl;
use crate::ApiError;
use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use memmap2::MmapMut;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// Bodies this large or larger are read into a memory map of their own.
const MAP_AT: usize = 1 << 20;

/// The budget of bytes buffered across all connections, in KiB units (a permit a KiB).
pub(crate) struct Budget {
    sem: Arc<Semaphore>,
    bytes: u64,
}

impl Budget {
    pub(crate) fn new(bytes: u64) -> Self {
        let kib = usize::try_from(bytes.div_ceil(1024)).unwrap_or(usize::MAX);
        Self {
            sem: Arc::new(Semaphore::new(kib.min(Semaphore::MAX_PERMITS))),
            bytes,
        }
    }

    /// Takes `kib` KiB more from the budget, or refuses with 503.
    fn take(&self, kib: u64) -> Result<Option<OwnedSemaphorePermit>, ApiError> {
        if kib == 0 {
            return Ok(None);
        }
        let kib = u32::try_from(kib).unwrap_or(u32::MAX);
        self.sem
            .clone()
            .try_acquire_many_owned(kib)
            .map(Some)
            .map_err(|_| {
                let mut e = ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    None,
                    format!(
                        "busy: the bodies of other requests fill the {} bytes this server buffers at once (--max-buffered-bytes); retry",
                        self.bytes
                    ),
                );
                e.retry_after = Some(1);
                e
            })
    }
}

/// A body being read: small ones on the heap, large ones in a memory map.
enum Buffer {
    Heap(Vec<u8>),
    Map { map: MmapMut, len: usize },
}

/// A mapped body handed to the routes as [`Bytes`]; unmapped when the last copy goes.
struct MappedBody {
    map: MmapMut,
    len: usize,
}

impl AsRef<[u8]> for MappedBody {
    fn as_ref(&self) -> &[u8] {
        &self.map[..self.len]
    }
}

fn map(len: usize) -> Result<MmapMut, ApiError> {
    MmapMut::map_anon(len).map_err(|e| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            Some("body"),
            format!("cannot buffer the body: {e}"),
        )
    })
}

impl Buffer {
    fn new(declared: Option<u64>) -> Result<Self, ApiError> {
        Ok(match declared {
            Some(n) if n as usize >= MAP_AT => Self::Map {
                map: map(n as usize)?,
                len: 0,
            },
            Some(n) => Self::Heap(Vec::with_capacity(n as usize)),
            None => Self::Heap(Vec::new()),
        })
    }

    fn len(&self) -> usize {
        match self {
            Self::Heap(v) => v.len(),
            Self::Map { len, .. } => *len,
        }
    }

    /// Appends `data`; `room` is the most the body may hold (a chunked body, whose length
    /// is not declared, moves to a map of that size once it passes [`MAP_AT`]; a declared
    /// one below it never does).
    fn push(&mut self, data: &[u8], room: usize) -> Result<(), ApiError> {
        if let Self::Heap(v) = self
            && v.len() + data.len() > MAP_AT
        {
            let len = v.len();
            let mut m = map(room)?;
            m[..len].copy_from_slice(v);
            *self = Self::Map { map: m, len };
        }
        match self {
            Self::Heap(v) => v.extend_from_slice(data),
            Self::Map { map, len } => {
                map[*len..*len + data.len()].copy_from_slice(data);
                *len += data.len();
            }
        }
        Ok(())
    }

    fn into_bytes(self) -> Bytes {
        match self {
            Self::Heap(v) => Bytes::from(v),
            Self::Map { map, len } => Bytes::from_owner(MappedBody { map, len }),
        }
    }
}

/// Reads the whole body within the deadline, the size limit and the budget; the permit
/// holds the body's share of the budget until the request is answered.
async fn read(
    body: Body,
    ctl: &RequestCtl,
    st: &AppState,
) -> Result<(Bytes, Option<OwnedSemaphorePermit>), ApiError> {
    let limit = st.limits.max_body_bytes;
    let timeout = st.limits.body_timeout;
    let deadline = tokio::time::Instant::from_std(ctl.head_read + timeout);
    // A declared length is taken from the budget whole, before anything is read.
    let mut held = ctl.declared.unwrap_or(0).div_ceil(1024);
    let mut permit = st.budget.take(held)?;
    let mut buf = Buffer::new(ctl.declared)?;
    let mut body = body;
    loop {
        let frame = match tokio::time::timeout_at(deadline, body.frame()).await {
            Err(_) => {
                let of = ctl.declared.map(|n| format!(" of {n}")).unwrap_or_default();
                return Err(ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    Some("body"),
                    format!(
                        "the request body was not received within {:.1} s (--body-timeout): {}{of} bytes came",
                        timeout.as_secs_f64(),
                        buf.len()
                    ),
                ));
            }
            Ok(None) => break,
            Ok(Some(Err(e))) => {
                return Err(ApiError::field(
                    "body",
                    format!("cannot read the request body: {e}"),
                ));
            }
            Ok(Some(Ok(f))) => f,
        };
        let Ok(data) = frame.into_data() else {
            continue;
        };
        let len = buf.len() + data.len();
        if len > limit || ctl.declared.is_some_and(|n| len as u64 > n) {
            return Err(super::too_large(limit));
        }
        let need = (len as u64).div_ceil(1024);
        if need > held {
            // A chunked body takes from the budget as it comes.
            if let Some(more) = st.budget.take(need - held)? {
                permit = Some(match permit.take() {
                    Some(mut p) => {
                        p.merge(more);
                        p
                    }
                    None => more,
                });
            }
            held = need;
        }
        buf.push(&data, limit)?;
    }
    Ok((buf.into_bytes(), permit))
}

/// The layer that reads every request's body before its route runs.
pub(crate) async fn buffer(State(st): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let ctl = match req.extensions().get::<RequestCtl>() {
        Some(c) => c.clone(),
        // Not from the connection layer (it always adds one): the declared length.
        None => RequestCtl {
            declared: req
                .headers()
                .get(header::CONTENT_LENGTH)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.parse().ok()),
            head_read: Instant::now(),
            close: Default::default(),
        },
    };
    let (parts, body) = req.into_parts();
    if ctl.declared == Some(0) {
        return next.run(Request::from_parts(parts, Body::empty())).await;
    }
    match read(body, &ctl, &st).await {
        Ok((bytes, permit)) => {
            let r = next
                .run(Request::from_parts(parts, Body::from(bytes)))
                .await;
            drop(permit);
            r
        }
        Err(e) => {
            // The body was not read to its end: the connection cannot carry another request.
            ctl.close.store(true, Ordering::Release);
            crate::error::HttpError(e).into_response()
        }
    }
}
