//! A request over the daemon's size limit is RESOURCE_EXHAUSTED (gRPC's code for a message
//! over a configured limit, grpc/doc/statuscodes.md), with the limit in the message; tonic's
//! decoder says OUT_OF_RANGE. [`resource_exhausted`] rewrites that one status on its way out.

use http::HeaderValue;

use crate::common::limits::MAX_REQUEST_BYTES;

/// What tonic's decoder says of a message over `max_decoding_message_size`.
const TONIC_TOO_LARGE: &str = "decoded message length too large";

/// OUT_OF_RANGE, as `grpc-status` writes it.
const OUT_OF_RANGE: &[u8] = b"11";

/// Turns tonic's OUT_OF_RANGE for an over-size request into RESOURCE_EXHAUSTED naming the
/// request's size and the limit; every other response passes unchanged.
pub fn resource_exhausted<B>(mut response: http::Response<B>) -> http::Response<B> {
    let headers = response.headers_mut();
    if headers.get("grpc-status").map(HeaderValue::as_bytes) != Some(OUT_OF_RANGE) {
        return response;
    }
    let Some(message) = headers
        .get("grpc-message")
        .map(|v| percent_decoded(v.as_bytes()))
    else {
        return response;
    };
    if !message.contains(TONIC_TOO_LARGE) {
        return response;
    }
    let size = found_bytes(&message)
        .map(|n| format!("{n} bytes"))
        .unwrap_or_else(|| "larger".to_string());
    let text = format!(
        "the request is {size}, over the daemon's limit of {MAX_REQUEST_BYTES} bytes ({} KiB)",
        MAX_REQUEST_BYTES / 1024
    );
    headers.insert("grpc-status", HeaderValue::from_static("8"));
    if let Ok(value) = HeaderValue::from_str(&text) {
        headers.insert("grpc-message", value);
    }
    response
}

/// `found 600004 bytes` in tonic's message.
fn found_bytes(message: &str) -> Option<u64> {
    let after = message.split("found ").nth(1)?;
    after.split_whitespace().next()?.parse().ok()
}

/// A `grpc-message` value, percent-decoded (gRPC's encoding of the status message).
fn percent_decoded(bytes: &[u8]) -> String {
    percent_encoding::percent_decode(bytes)
        .decode_utf8_lossy()
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response(status: &str, message: &str) -> http::Response<()> {
        http::Response::builder()
            .header("grpc-status", status)
            .header("grpc-message", message)
            .body(())
            .unwrap()
    }

    #[test]
    fn an_over_size_request_is_resource_exhausted_with_the_limit() {
        let out = resource_exhausted(response(
            "11",
            "Error,%20decoded%20message%20length%20too%20large:%20found%20600004%20bytes,%20the%20limit%20is:%20262144%20bytes",
        ));
        assert_eq!(out.headers()["grpc-status"], "8");
        let message = out.headers()["grpc-message"].to_str().unwrap();
        assert!(message.contains("600004 bytes"), "{message}");
        assert!(message.contains("262144 bytes (256 KiB)"), "{message}");
    }

    #[test]
    fn other_statuses_pass_unchanged() {
        let out = resource_exhausted(response("11", "angle out of range"));
        assert_eq!(out.headers()["grpc-status"], "11");
        let out = resource_exhausted(response("3", "decoded message length too large"));
        assert_eq!(out.headers()["grpc-status"], "3");
    }
}
