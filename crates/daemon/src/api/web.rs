//! The operator's console in the browser, on `[web] listen`: the page (the files embedded by
//! `trical-console`) and the very `trical.v1.Bench` service of the gRPC port, spoken over
//! gRPC-Web (`tonic-web`), on one origin. No second API: the page's calls go through the same
//! tokens, limits and events as the CLI's.
//!
//! Same origin only: a request that carries an `Origin` other than this endpoint's own
//! (`http(s)://<Host>`) is refused with 403 and no CORS header is ever sent, so a page of another
//! site open in the operator's browser can neither call the API nor read its answers. The page
//! itself is served with a Content-Security-Policy that allows nothing from outside the origin
//! (a lab PC is often offline, and nothing should be fetched from elsewhere anyway).

use axum::body::Body;
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use trical_proto::v1::bench_server::BenchServer;

use crate::api::service::BenchService;

/// The console's Content-Security-Policy: scripts, styles and calls from this origin only; the
/// certificate is shown in a sandboxed frame from a `srcdoc`, downloads are `blob:` URLs.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
     style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; \
     frame-src 'self' blob:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// Whether the console is reached over TLS (the scheme of its own origin).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// `http://`.
    Http,
    /// `https://` (`[server] tls_cert` and `tls_key` configured).
    Https,
}

impl Scheme {
    fn prefix(self) -> &'static str {
        match self {
            Scheme::Http => "http://",
            Scheme::Https => "https://",
        }
    }
}

/// The console's routes: the page and its files, and `bench` over gRPC-Web.
pub fn app(bench: BenchServer<BenchService>, scheme: Scheme) -> axum::Router {
    tonic::service::Routes::new(bench)
        .into_axum_router()
        .layer(tonic_web::GrpcWebLayer::new())
        .route("/", get(page))
        .route("/{file}", get(file))
        .layer(axum::middleware::from_fn_with_state(scheme, same_origin))
}

async fn page() -> Response {
    asset_response(trical_console::INDEX)
}

async fn file(Path(name): Path<String>) -> Response {
    match trical_console::asset(&name) {
        Some(asset) => asset_response(asset),
        None => (
            StatusCode::NOT_FOUND,
            format!("the console has no file {name:?}\n"),
        )
            .into_response(),
    }
}

fn asset_response(asset: &'static trical_console::Asset) -> Response {
    let mut response = Response::new(Body::from(asset.bytes));
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    // Each daemon build embeds its own console: revalidate rather than run a stale page
    // against a newer API.
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    response
}

/// The origin a request was addressed to: `scheme://host[:port]` from `Host` (HTTP/1.1) or the
/// URI's authority (HTTP/2).
fn own_origin(request: &Request, scheme: Scheme) -> Option<String> {
    let host = request
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .map(str::to_string)
        .or_else(|| request.uri().authority().map(|a| a.to_string()))?;
    Some(format!("{}{}", scheme.prefix(), host))
}

/// Refuses a request from a page of another origin (403, no CORS headers); lets through those
/// without an `Origin` (the browser's own navigation, `curl`, gRPC clients) and those of the
/// console's own origin.
async fn same_origin(State(scheme): State<Scheme>, request: Request, next: Next) -> Response {
    if let Some(origin) = request.headers().get(header::ORIGIN) {
        let own = own_origin(&request, scheme);
        if own.as_deref().map(str::as_bytes) != Some(origin.as_bytes()) {
            tracing::warn!(
                origin = ?origin,
                own = ?own,
                path = %request.uri().path(),
                "refused a console request from another origin"
            );
            return (
                StatusCode::FORBIDDEN,
                format!(
                    "this console answers its own origin ({}) only, not {:?}\n",
                    own.unwrap_or_else(|| "unknown".to_string()),
                    origin
                ),
            )
                .into_response();
        }
    }
    next.run(request).await
}
