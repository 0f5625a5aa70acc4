//! libFuzzer target: request decoding (content type, query, body) must never panic.
//!
//! `cargo fuzz run --fuzz-dir src/server/fuzz -s none decode_request -- -max_total_time=60`
//! Input layout: first byte picks the content type, the next up to 64 bytes
//! (to the first NUL) are the query string, the rest is the body.
#![no_main]

use libfuzzer_sys::fuzz_target;
use server::input::{decode_request, Limits};

const CONTENT_TYPES: [&str; 6] = [
    "image/png",
    "image/jpeg",
    "application/octet-stream",
    "multipart/form-data; boundary=FZ",
    "multipart/form-data",
    "text/plain",
];

fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else { return };
    let content_type = CONTENT_TYPES[kind as usize % CONTENT_TYPES.len()];
    let split = rest.iter().take(64).position(|&b| b == 0).unwrap_or(rest.len().min(64));
    let query = String::from_utf8_lossy(&rest[..split]).to_string();
    let body = rest.get(split + 1..).unwrap_or_default().to_vec();
    let limits = Limits { max_body_bytes: 1 << 16, max_side: 256, max_pixels: 20_000 };
    let runtime = tokio::runtime::Builder::new_current_thread().build().expect("runtime");
    let _ = runtime.block_on(decode_request::<api::RefineParams>(
        Some(content_type),
        Some(&query),
        body.into(),
        &limits,
    ));
});
