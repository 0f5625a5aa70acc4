//! A mutation fuzzer of request decoding (body + content type + query → frame
//! and parameters), on stable Rust: `cargo fuzz` needs a nightly toolchain,
//! which our build machines do not have.
//!
//! `cargo run --release -p server --example fuzz_decode -- [SECONDS] [SEED]`
//!
//! Starts from valid requests of every kind (PNG, JPEG, raw gray, multipart,
//! every parameter type), applies random byte flips, insertions, deletions,
//! truncations and splices to the body and the query, and decodes each one
//! with small limits. Any panic is a crash: it is caught, counted, and the
//! input is written to `target/fuzz-crashes/`. Prints executions, the share
//! decoded successfully, the error codes seen, and the crashes. Not
//! coverage-guided: a smoke-level fuzzer, not a replacement for libFuzzer.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use server::input::{decode_request, Limits};

fn encoded(format: image::ImageFormat, w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 5) as u8, (y * 3) as u8, ((x + y) * 7) as u8])
    });
    let mut out = Vec::new();
    img.write_to(&mut Cursor::new(&mut out), format).expect("encode");
    out
}

fn multipart(image: &[u8], media: &str, params: &str) -> Vec<u8> {
    let mut body = format!(
        "--FZ\r\nContent-Disposition: form-data; name=\"params\"\r\n\r\n{params}\r\n--FZ\r\nContent-Disposition: form-data; name=\"image\"\r\nContent-Type: {media}\r\n\r\n"
    )
    .into_bytes();
    body.extend_from_slice(image);
    body.extend_from_slice(b"\r\n--FZ--\r\n");
    body
}

fn mutate(rng: &mut impl Rng, data: &mut Vec<u8>, corpus: &[Vec<u8>]) {
    for _ in 0..rng.random_range(1..8) {
        match rng.random_range(0..6) {
            0 if !data.is_empty() => {
                let i = rng.random_range(0..data.len());
                data[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !data.is_empty() => {
                let i = rng.random_range(0..data.len());
                data[i] = rng.random();
            }
            2 => {
                let i = rng.random_range(0..=data.len());
                let extra: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                data.splice(i..i, extra);
            }
            3 if !data.is_empty() => {
                let i = rng.random_range(0..data.len());
                let j = (i + rng.random_range(1..64)).min(data.len());
                data.drain(i..j);
            }
            4 if !data.is_empty() => data.truncate(rng.random_range(0..data.len())),
            _ => {
                let other = &corpus[rng.random_range(0..corpus.len())];
                if !other.is_empty() && !data.is_empty() {
                    let (i, j) = (rng.random_range(0..data.len()), rng.random_range(0..other.len()));
                    let n = rng.random_range(1..=64).min(other.len() - j).min(data.len() - i);
                    data[i..i + n].copy_from_slice(&other[j..j + n]);
                }
            }
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(30);
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let png = encoded(image::ImageFormat::Png, 40, 30);
    let jpeg = encoded(image::ImageFormat::Jpeg, 40, 30);
    let gray = vec![128u8; 12 * 10];
    let seeds: Vec<(&str, Vec<u8>, &str)> = vec![
        ("image/png", png.clone(), "strategy=cem&seed=3&roi=0,0,20,20"),
        ("image/jpeg", jpeg.clone(), "latent=0.1,0.2,-0.3,1&threshold=0.7"),
        ("application/octet-stream", gray.clone(), "width=12&height=10&return_templates=true"),
        (
            "multipart/form-data; boundary=FZ",
            multipart(&png, "image/png", r#"{"seed": 2, "roi": [0, 0, 8, 8]}"#),
            "",
        ),
        (
            "multipart/form-data; boundary=FZ",
            multipart(&gray, "application/octet-stream", r#"{"width": 12, "height": 10}"#),
            "samples=45",
        ),
    ];
    let corpus: Vec<Vec<u8>> = seeds.iter().map(|s| s.1.clone()).collect();
    let content_types = [
        "image/png",
        "image/jpeg",
        "application/octet-stream",
        "multipart/form-data; boundary=FZ",
        "text/plain",
        "",
    ];
    let limits = Limits { max_body_bytes: 1 << 16, max_side: 256, max_pixels: 20_000 };
    let runtime = tokio::runtime::Builder::new_current_thread().build().expect("runtime");
    std::panic::set_hook(Box::new(|_| {}));
    let (mut executions, mut decoded, mut crashes) = (0u64, 0u64, 0u64);
    let mut codes: BTreeMap<&'static str, u64> = BTreeMap::new();
    let until = Instant::now() + Duration::from_secs(seconds);
    while Instant::now() < until {
        let (ct, body, query) = &seeds[rng.random_range(0..seeds.len())];
        let mut body = body.clone();
        let mut query = query.as_bytes().to_vec();
        if rng.random_bool(0.8) {
            mutate(&mut rng, &mut body, &corpus);
        }
        if rng.random_bool(0.3) {
            mutate(&mut rng, &mut query, &corpus);
        }
        let ct = if rng.random_bool(0.9) {
            ct.to_string()
        } else {
            content_types[rng.random_range(0..content_types.len())].to_string()
        };
        let query = String::from_utf8_lossy(&query).to_string();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            runtime.block_on(decode_request::<api::RefineParams>(
                Some(&ct),
                Some(&query),
                body.clone().into(),
                &limits,
            ))
        }));
        executions += 1;
        match outcome {
            Ok(Ok(_)) => decoded += 1,
            Ok(Err(e)) => *codes.entry(e.code).or_default() += 1,
            Err(_) => {
                crashes += 1;
                let dir = std::path::Path::new("target/fuzz-crashes");
                let _ = std::fs::create_dir_all(dir);
                let _ = std::fs::write(dir.join(format!("crash-{executions}.bin")), &body);
                let _ =
                    std::fs::write(dir.join(format!("crash-{executions}.txt")), format!("{ct}\n{query}\n"));
            }
        }
    }
    println!("fuzz_decode: {executions} executions in {seconds} s (seed {seed}), {decoded} decoded, {crashes} crashes");
    for (code, n) in codes {
        println!("  {code}: {n}");
    }
    if crashes > 0 {
        std::process::exit(1);
    }
}
