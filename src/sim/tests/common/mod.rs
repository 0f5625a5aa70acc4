//! What the sim crate's tests share.

use sim::render::Rendered;

/// The box `[x1, y1, x2, y2]` (exclusive ends) and count of the pixels
/// where `frame` shows part `index`, read straight off its id buffer.
pub fn mask_bounds(frame: &Rendered, index: usize) -> (Option<[usize; 4]>, usize) {
    let mut bounds: Option<[usize; 4]> = None;
    let mut count = 0;
    for (i, &id) in frame.part_ids.iter().enumerate() {
        if id == index as u32 {
            let (x, y) = (i % frame.width, i / frame.width);
            let b = bounds.get_or_insert([x, y, x + 1, y + 1]);
            *b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
            count += 1;
        }
    }
    (bounds, count)
}
