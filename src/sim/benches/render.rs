//! Scene generation plus rendering on one core, 25 nuts: the paper style
//! at three sizes, the styled renderer at 640×480.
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

/// Generate and render one styled scene of 25 nuts at 640×480: the
/// randomized training style and the held-out style (lights with soft
/// shadows, the room in reflections, camera effects).
#[divan::bench(args = ["randomized", "held_out"], sample_count = 5, sample_size = 1)]
fn styled(bencher: Bencher, style: &str) {
    let style = sim::look::Style::from_name(style).unwrap_or(sim::look::Style::Randomized);
    let config = SceneConfig::styled(Preset::Poses, style, 3);
    bencher.bench(|| render(&Scene::generate(config)));
}
