//! Scene generation plus rendering on one core, 25 nuts.
//!
//! Run: `cargo bench -p sim --bench render`.

use divan::Bencher;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};

fn main() {
    divan::main();
}

/// Generate and render one `poses` scene of 25 nuts at each size.
#[divan::bench(args = [(640, 480), (1280, 720), (1920, 1080)], sample_count = 10, sample_size = 1)]
fn generate_and_render(bencher: Bencher, size: (usize, usize)) {
    let config = SceneConfig { width: size.0, height: size.1, ..SceneConfig::new(Preset::Poses, 3) };
    bencher.bench(|| render(&Scene::generate(config)));
}
