//! ZNCC throughput: K = 150 templates of 64x64 scored against one frame,
//! best score and position of each (what one CEM step needs).
//!
//! Run: `cargo bench -p kernels --bench zncc`. Thread counts are set per
//! benchmark with a dedicated rayon pool.

use divan::Bencher;
use kernels::image::{GrayImage, ImageView};
use kernels::zncc::{MatchContext, Method};

const K: usize = 150;
const T: usize = 64;

fn main() {
    divan::main();
}

/// A textured frame: overlapping bright rings on a bumpy background.
fn frame(width: usize, height: usize) -> GrayImage {
    let pixels = (0..width * height)
        .map(|i| {
            let (x, y) = ((i % width) as f32, (i / width) as f32);
            let background = 0.15 + 0.05 * (x * 0.11).sin() * (y * 0.07).cos();
            let (cx, cy) = ((x % 50.0) - 25.0, (y % 45.0) - 22.0);
            let r = (cx * cx + cy * cy).sqrt();
            let ring = if (8.0..20.0).contains(&r) { 0.6 + 0.2 * (r * 0.5).cos() } else { 0.0 };
            (background + ring).min(1.0)
        })
        .collect();
    GrayImage::new(width, height, pixels).expect("sizes match")
}

/// K distinct ring-like templates, as a decoder batch would hold.
fn templates() -> Vec<GrayImage> {
    (0..K)
        .map(|k| {
            let inner = 6.0 + (k % 7) as f32;
            let outer = inner + 8.0 + (k % 5) as f32;
            let pixels = (0..T * T)
                .map(|i| {
                    let (x, y) = ((i % T) as f32 - 31.5, (i / T) as f32 - 31.5);
                    let r = (x * x + y * y).sqrt();
                    if (inner..outer).contains(&r) {
                        0.7 + 0.002 * k as f32
                    } else {
                        0.15
                    }
                })
                .collect();
            GrayImage::new(T, T, pixels).expect("sizes match")
        })
        .collect()
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool")
}

fn run_batch(bencher: Bencher, frame: &GrayImage, method: Method, threads: usize) {
    let templates = templates();
    let views: Vec<ImageView<'_>> = templates.iter().map(GrayImage::view).collect();
    let ctx = MatchContext::with_method(frame.view(), T, T, method).expect("template fits");
    let pool = pool(threads);
    bencher.bench(|| pool.install(|| ctx.best_batch(&views).expect("sizes match")));
}

/// K = 150 against a full 640x480 frame (FFT path).
#[divan::bench(args = [1, 2], sample_count = 15, sample_size = 1)]
fn frame_640x480(bencher: Bencher, threads: usize) {
    run_batch(bencher, &frame(640, 480), Method::Auto, threads);
}

/// K = 150 against a 320x240 frame (FFT path).
#[divan::bench(args = [1, 2], sample_count = 20, sample_size = 1)]
fn frame_320x240(bencher: Bencher, threads: usize) {
    run_batch(bencher, &frame(320, 240), Method::Auto, threads);
}

/// K = 150 against an 80x80 window around a candidate box, each method.
#[divan::bench(args = [Method::Auto, Method::Fft, Method::Direct], sample_count = 30)]
fn window_80x80_2_threads(bencher: Bencher, method: Method) {
    run_batch(bencher, &frame(80, 80), method, 2);
}

/// K = 150 against a 64x64 crop: one position each (direct path).
#[divan::bench(args = [1, 2], sample_count = 100)]
fn crop_64x64(bencher: Bencher, threads: usize) {
    run_batch(bencher, &frame(64, 64), Method::Auto, threads);
}

/// Building the per-frame context (spectrum, integral images, norms).
#[divan::bench(args = [(320, 240), (640, 480), (1920, 1080)], sample_count = 20)]
fn context_build(bencher: Bencher, size: (usize, usize)) {
    let frame = frame(size.0, size.1);
    bencher.bench(|| MatchContext::new(frame.view(), T, T).expect("template fits"));
}
