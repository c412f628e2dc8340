//! The studio as a local tool: what reaches the router, and how.
//!
//! - Connections are capped ([`MAX_CONNECTIONS`]); each request's head (request line
//!   and headers) must arrive within [`HEAD_TIMEOUT`] and fit [`MAX_LINE`] /
//!   [`MAX_HEAD`], checked here before hyper parses it, so a half-sent request cannot
//!   hold a descriptor for long and every refusal (408, 414, 431, 503) has the JSON
//!   error body of the API. Connections serve one request each (no keep-alive), so
//!   every request passes this check.
//! - [`guard`] (a middleware on every route) refuses requests from other sites: a
//!   `Host` that is neither `localhost` nor an IP literal (DNS rebinding names a
//!   domain), an `Origin` of another host, a `POST` whose body is not JSON (a
//!   cross-site form cannot send `application/json` without a CORS preflight, which
//!   the studio never grants); and it reads request bodies within [`BODY_TIMEOUT`].
//!   Every answer carries a Content-Security-Policy that lets the page run its own
//!   script files only.
//! - Views, meshes, picks and exports share a pool of worker threads ([`blocking`]):
//!   at most one per core runs, at most [`QUEUE`] wait (503 beyond), and a request
//!   whose client has gone is cancelled: its queued work never starts, and running
//!   meshing stops at its next progress report.

use crate::error::ApiError;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;

/// Open connections at once; more wait in the listener's backlog.
pub const MAX_CONNECTIONS: usize = 64;
/// The time a client has to send a request's line and headers.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);
/// The time a client has to send a request's body.
pub const BODY_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest request line (method, path and query).
pub const MAX_LINE: usize = 8 << 10;
/// The largest request head.
pub const MAX_HEAD: usize = 32 << 10;
/// The largest request body (edit files are a few kB).
pub const MAX_BODY: usize = 1 << 20;
/// Requests that may wait for a worker.
pub const QUEUE: usize = 32;

/// Accepts connections on `listener` and serves `router` on each until the process
/// ends.
pub(crate) async fn serve(listener: TcpListener, router: axum::Router) -> std::io::Result<()> {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let permit = slots.clone().acquire_owned().await.expect("never closed");
        let stream = match listener.accept().await {
            Ok((s, _)) => s,
            // Out of descriptors, or a connection reset before it was accepted: wait
            // a moment rather than stop serving.
            Err(_) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let router = router.clone();
        tokio::spawn(async move {
            let _permit = permit;
            connection(stream, router).await;
        });
    }
}

async fn connection(mut stream: TcpStream, router: axum::Router) {
    let head = match tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut stream)).await {
        Err(_) => {
            let e = ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!("the request's headers did not arrive within {HEAD_TIMEOUT:?}"),
            );
            return refuse(stream, e).await;
        }
        Ok(Err(Some(e))) => return refuse(stream, e).await,
        Ok(Err(None)) => return,
        Ok(Ok(head)) => head,
    };
    let io = hyper_util::rt::TokioIo::new(Prefixed {
        head,
        at: 0,
        stream,
    });
    let service = hyper::service::service_fn(move |req: Request<hyper::body::Incoming>| {
        use tower::ServiceExt;
        router.clone().oneshot(req.map(Body::new))
    });
    let _ = hyper::server::conn::http1::Builder::new()
        .keep_alive(false)
        .max_buf_size(MAX_HEAD.max(8192) * 2)
        .serve_connection(io, service)
        .await;
}

/// The request head (through the blank line), and whatever body bytes came with it;
/// `Err(Some)` to refuse it, `Err(None)` when the client left.
async fn read_head(stream: &mut TcpStream) -> Result<Vec<u8>, Option<ApiError>> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    loop {
        let n = stream.read(&mut chunk).await.map_err(|_| None)?;
        if n == 0 {
            return Err(None);
        }
        let scanned = buf.len().saturating_sub(3);
        buf.extend_from_slice(&chunk[..n]);
        let line_end = buf.windows(2).position(|w| w == b"\r\n");
        if line_end.unwrap_or(buf.len()) > MAX_LINE {
            return Err(Some(ApiError::new(
                StatusCode::URI_TOO_LONG,
                format!("the request line is longer than {MAX_LINE} bytes"),
            )));
        }
        if buf[scanned..].windows(4).any(|w| w == b"\r\n\r\n") {
            return Ok(buf);
        }
        if buf.len() > MAX_HEAD {
            return Err(Some(ApiError::new(
                StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
                format!("the request's headers exceed {MAX_HEAD} bytes"),
            )));
        }
    }
}

/// Writes `e` as a complete HTTP response and closes the connection.
async fn refuse(mut stream: TcpStream, e: ApiError) {
    let status = e.status;
    let body = serde_json::json!({"error": e.message}).to_string();
    let text = format!(
        "HTTP/1.1 {} {}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
        status.as_u16(),
        status.canonical_reason().unwrap_or(""),
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(2), stream.write_all(text.as_bytes())).await;
    let _ = stream.shutdown().await;
}

/// A stream whose first bytes were read already.
struct Prefixed {
    head: Vec<u8>,
    at: usize,
    stream: TcpStream,
}

impl AsyncRead for Prefixed {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        out: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        if self.at < self.head.len() {
            let n = (self.head.len() - self.at).min(out.remaining());
            let at = self.at;
            out.put_slice(&self.head[at..at + n]);
            self.at += n;
            return Poll::Ready(Ok(()));
        }
        Pin::new(&mut self.stream).poll_read(cx, out)
    }
}

impl AsyncWrite for Prefixed {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// Whether a `Host` (or an `Origin`'s host) names this machine: `localhost`, or an
/// IP literal (a rebinding attack needs a domain name), with any port.
fn local_host(host: &str) -> bool {
    let name = if let Some(v6) = host.strip_prefix('[') {
        return v6
            .split_once(']')
            .is_some_and(|(ip, _)| ip.parse::<std::net::Ipv6Addr>().is_ok());
    } else {
        host.rsplit_once(':')
            .filter(|(_, port)| port.parse::<u16>().is_ok())
            .map_or(host, |(name, _)| name)
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::Ipv4Addr>().is_ok()
}

/// The router's gate (see the module docs).
pub(crate) async fn guard(req: Request<Body>, next: Next) -> Response {
    let forbidden = |m: String| ApiError::new(StatusCode::FORBIDDEN, m).into_response();
    let headers = req.headers();
    if let Some(host) = headers.get(header::HOST) {
        let host = host.to_str().unwrap_or("");
        if !local_host(host) {
            return forbidden(format!(
                "Host `{host}` is not this machine: the studio answers localhost and IP addresses only"
            ));
        }
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("");
        let host = origin
            .strip_prefix("http://")
            .or_else(|| origin.strip_prefix("https://"))
            .unwrap_or("");
        if !local_host(host) {
            return forbidden(format!(
                "requests from `{origin}` are refused: only the studio's own page may call it"
            ));
        }
    }
    if req.method() == Method::POST {
        let json = headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|t| {
                t.split(';')
                    .next()
                    .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
            });
        if !json {
            return ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "POST requests take Content-Type: application/json",
            )
            .into_response();
        }
    }
    let (parts, body) = req.into_parts();
    let bytes = match tokio::time::timeout(BODY_TIMEOUT, axum::body::to_bytes(body, MAX_BODY)).await
    {
        Err(_) => {
            return ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!("the request's body did not arrive within {BODY_TIMEOUT:?}"),
            )
            .into_response();
        }
        Ok(Err(_)) => {
            return ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("the request's body is larger than {MAX_BODY} bytes, or broken off"),
            )
            .into_response();
        }
        Ok(Ok(b)) => b,
    };
    let mut response = next
        .run(Request::from_parts(parts, Body::from(bytes)))
        .await;
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        header::HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        header::HeaderValue::from_static("nosniff"),
    );
    response
}

/// The page runs only its own scripts: no inline script, no `on…=` handler, no
/// `eval`, no other site. A string that slipped into the page as markup (a model
/// file's parameter name, say) could not run. `data:` is for the live stream's
/// base64 meshes, which the page decodes with `fetch`.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
     img-src 'self' blob: data:; connect-src 'self' data:; base-uri 'none'; form-action 'none'; \
     frame-ancestors 'none'";

/// The 405 of a route that exists with other methods.
pub(crate) async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("this API call does not take {method}; see docs/studio.md for its methods"),
    )
}

/// A flag a request's work checks: set when the client went away.
#[derive(Clone, Default)]
pub(crate) struct Cancel(Arc<AtomicBool>);

/// What a cancelled request's work unwinds with (caught by [`blocking`]).
struct Cancelled;

impl Cancel {
    /// Stops the work (unwinding to [`blocking`]) once the client is gone.
    pub(crate) fn check(&self) {
        if self.0.load(Ordering::Relaxed) {
            std::panic::resume_unwind(Box::new(Cancelled));
        }
    }
}

/// Sets the flag unless disarmed: the request future was dropped.
struct CancelOnDrop(Option<Cancel>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(c) = self.0.take() {
            c.0.store(true, Ordering::Relaxed);
        }
    }
}

struct Pool {
    workers: Arc<Semaphore>,
    waiting: AtomicUsize,
}

fn pool() -> &'static Pool {
    static POOL: OnceLock<Pool> = OnceLock::new();
    POOL.get_or_init(|| Pool {
        workers: Arc::new(Semaphore::new(
            std::thread::available_parallelism().map_or(2, |n| n.get()),
        )),
        waiting: AtomicUsize::new(0),
    })
}

/// Counts a request among those waiting while it lives.
struct Waiting(&'static AtomicUsize);

impl Drop for Waiting {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Runs `f` on a worker of the shared pool (see the module docs).
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce(&Cancel) -> T + Send + 'static,
) -> Result<T, ApiError> {
    let pool = pool();
    if pool.waiting.fetch_add(1, Ordering::Relaxed) >= QUEUE {
        pool.waiting.fetch_sub(1, Ordering::Relaxed);
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("the studio is busy: {QUEUE} requests wait for a worker; try again shortly"),
        ));
    }
    let waiting = Waiting(&pool.waiting);
    let worker = pool
        .workers
        .clone()
        .acquire_owned()
        .await
        .expect("never closed");
    drop(waiting);
    let cancel = Cancel::default();
    let mut armed = CancelOnDrop(Some(cancel.clone()));
    let ran = tokio::task::spawn_blocking(move || {
        let _worker = worker;
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&cancel)))
    })
    .await;
    armed.0 = None;
    match ran {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(p)) if p.is::<Cancelled>() => Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "cancelled: the client went away",
        )),
        Ok(Err(_)) | Err(_) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the request's work failed unexpectedly",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::local_host;

    #[test]
    fn only_this_machine_is_a_local_host() {
        for ok in [
            "localhost",
            "localhost:8080",
            "127.0.0.1:9",
            "[::1]:80",
            "10.0.0.2",
        ] {
            assert!(local_host(ok), "{ok}");
        }
        for bad in [
            "evil",
            "evil:8080",
            "localhost.evil.com",
            "127.0.0.1.nip.io",
            "",
            "[x]:1",
        ] {
            assert!(!local_host(bad), "{bad}");
        }
    }
}
