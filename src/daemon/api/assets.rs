//! The web UI, embedded in the binary from `web/` (no CDN, no build step).

use axum::http::{Method, StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};

/// `(path under web/, content type, bytes)`; every file in `web/` must be
/// listed (a test checks).
macro_rules! assets {
    ($($file:literal => $mime:literal),* $(,)?) => {
        pub(crate) const ASSETS: &[(&str, &str, &[u8])] = &[
            $(($file, $mime, include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/web/", $file)))),*
        ];
    };
}

assets! {
    "index.html" => "text/html; charset=utf-8",
    "api.html" => "text/html; charset=utf-8",
    "style.css" => "text/css; charset=utf-8",
    "app.js" => "text/javascript; charset=utf-8",
    "api.js" => "text/javascript; charset=utf-8",
    "dom.js" => "text/javascript; charset=utf-8",
    "field.js" => "text/javascript; charset=utf-8",
    "charts.js" => "text/javascript; charset=utf-8",
    "paths.js" => "text/javascript; charset=utf-8",
    "runs.js" => "text/javascript; charset=utf-8",
    "calibration.js" => "text/javascript; charset=utf-8",
    "robot.js" => "text/javascript; charset=utf-8",
    "tune.js" => "text/javascript; charset=utf-8",
    "drive.js" => "text/javascript; charset=utf-8",
}

/// Looks an asset up by its URL path (`/` is `index.html`).
pub(crate) fn find(path: &str) -> Option<(&'static str, &'static [u8])> {
    let name = path.trim_start_matches('/');
    let name = if name.is_empty() { "index.html" } else { name };
    ASSETS.iter().find(|(f, _, _)| *f == name).map(|(_, m, b)| (*m, *b))
}

/// Serves the UI (GET and HEAD); anything else is a JSON 404 (unknown
/// path) or 405 (a UI file with another method).
pub async fn serve(method: Method, uri: Uri) -> Response {
    let path = uri.path();
    if path.starts_with("/api/") {
        return super::error::ApiError::not_found(format!("no endpoint {path}; see /api/docs"))
            .into_response();
    }
    match find(path) {
        Some((mime, body)) if method == Method::GET || method == Method::HEAD => {
            ([(header::CONTENT_TYPE, mime), (header::CACHE_CONTROL, "no-cache")], body).into_response()
        }
        Some(_) => {
            super::error::ApiError(StatusCode::METHOD_NOT_ALLOWED, format!("{method} {path}: only GET"))
                .into_response()
        }
        None => super::error::ApiError::not_found(format!("no page {path}")).into_response(),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_web_file_is_embedded() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/web");
        for entry in std::fs::read_dir(dir).unwrap() {
            let name = entry.unwrap().file_name().into_string().unwrap();
            assert!(super::find(&name).is_some(), "web/{name} is not listed in ASSETS");
        }
        assert!(super::find("/").is_some());
    }
}
