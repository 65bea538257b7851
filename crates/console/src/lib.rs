//! The operator's console in the browser, built and embedded: what `tricald` serves at
//! `[web] listen` (see `tricald::api::web`).
//!
//! Invariant: this crate knows nothing of the daemon, of gRPC or of HTTP. It holds the bytes of
//! `dist/` (committed; `web/build.mjs` rebuilds it from `web/src`, `web/static` and the
//! repository's `proto/`, and `tests/bundle.rs` fails when the committed files differ from a
//! rebuild) and says which content type each one has. A machine with only Rust builds it: no
//! Node is needed unless the page itself changes.

/// One file of the console.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Asset {
    /// Its path under the console's root, without the leading slash (`console.js`).
    pub path: &'static str,
    /// Its `Content-Type`.
    pub content_type: &'static str,
    /// Its bytes.
    pub bytes: &'static [u8],
}

/// Every file of `dist/`, the page first.
pub const ASSETS: &[Asset] = &[
    Asset {
        path: "index.html",
        content_type: "text/html; charset=utf-8",
        bytes: include_bytes!("../dist/index.html"),
    },
    Asset {
        path: "console.js",
        content_type: "text/javascript; charset=utf-8",
        bytes: include_bytes!("../dist/console.js"),
    },
    Asset {
        path: "console.css",
        content_type: "text/css; charset=utf-8",
        bytes: include_bytes!("../dist/console.css"),
    },
];

/// The page served at `/`.
pub const INDEX: &Asset = &ASSETS[0];

/// The file at `path` (no leading slash; empty for the page), if the console has it.
pub fn asset(path: &str) -> Option<&'static Asset> {
    if path.is_empty() {
        return Some(INDEX);
    }
    ASSETS.iter().find(|a| a.path == path)
}

/// The total size of the first load (the page, its script and its style), bytes.
pub fn first_load_bytes() -> usize {
    ASSETS.iter().map(|a| a.bytes.len()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_file_is_embedded_and_nothing_else() {
        let dist = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dist");
        let mut built: Vec<String> = std::fs::read_dir(&dist)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        built.sort();
        let mut embedded: Vec<String> = ASSETS.iter().map(|a| a.path.to_string()).collect();
        embedded.sort();
        assert_eq!(built, embedded, "dist/ and ASSETS must name the same files");
    }

    #[test]
    fn the_page_is_found_at_the_root_and_unknown_paths_are_not() {
        assert_eq!(asset("").unwrap().path, "index.html");
        assert_eq!(
            asset("console.js").unwrap().content_type,
            "text/javascript; charset=utf-8"
        );
        assert!(asset("../Cargo.toml").is_none());
        assert!(asset("nothing.js").is_none());
    }
}
