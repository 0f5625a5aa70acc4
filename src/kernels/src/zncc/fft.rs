//! Cross-correlation through the frame's spectrum, shared by every template.
//!
//! The frame (mean removed) is transformed once at a fast padded size and
//! kept in column-major layout. Templates go through in pairs: two real
//! templates `A` and `B` are packed as `A − iB`, zero-padded, transformed,
//! multiplied by the frame's spectrum times the conjugate, and transformed
//! back; the real part of the result is `A`'s correlation and the
//! imaginary part `B`'s. That costs one complex round trip per pair, which
//! is cheaper than two real round trips at these sizes. Positions where the
//! template lies inside the frame never wrap around, so valid mode needs no
//! padding beyond the frame's own size.

use std::sync::{Arc, Mutex};

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::image::ImageView;

/// Columns transformed together: 16 columns of 512 complex values fill 128 KiB,
/// so a block stays in L2 through gather, FFT, multiply, inverse and scatter.
const BLOCK: usize = 16;

/// The frame's spectrum and FFT plans for one frame and template size.
pub(crate) struct FftCorrelator {
    padded_width: usize,
    padded_height: usize,
    out_width: usize,
    out_height: usize,
    template_width: usize,
    template_height: usize,
    /// Column-major: `spectrum[kx * padded_height + ky]`.
    spectrum: Vec<Complex<f32>>,
    row_forward: Arc<dyn Fft<f32>>,
    row_inverse: Arc<dyn Fft<f32>>,
    column_forward: Arc<dyn Fft<f32>>,
    column_inverse: Arc<dyn Fft<f32>>,
    scratch_pool: Mutex<Vec<Scratch>>,
}

/// Buffers one pair's correlation needs; pooled so threads reuse them.
struct Scratch {
    /// Row-transformed input rows, `template_height x padded_width`
    /// (the frame's full height while building the spectrum).
    input_rows: Vec<Complex<f32>>,
    /// One block of columns, column-major `BLOCK x padded_height`.
    block: Vec<Complex<f32>>,
    /// Column-transformed output rows, `out_height x padded_width`.
    output_rows: Vec<Complex<f32>>,
    fft: Vec<Complex<f32>>,
}

impl std::fmt::Debug for FftCorrelator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftCorrelator")
            .field("padded_width", &self.padded_width)
            .field("padded_height", &self.padded_height)
            .finish_non_exhaustive()
    }
}

/// The length ≥ `n` (and ≥ 2) that rustfft transforms fastest, by a cost
/// model measured on this code's target machines: `len · log₂ len`, with a
/// 15 % penalty for each factor of 3 or 5 (powers of two run the fastest
/// kernels). 480 → 512, 640 → 640, 80 → 80, 1080 → 1080.
pub(crate) fn fast_length(n: usize) -> usize {
    let n = n.max(2);
    let cost = |m: usize| -> Option<f64> {
        let mut r = m;
        let mut odd_factors = 0;
        for p in [3, 5] {
            while r.is_multiple_of(p) {
                r /= p;
                odd_factors += 1;
            }
        }
        (r.is_power_of_two()).then(|| m as f64 * (m as f64).log2() * (1.0 + 0.15 * odd_factors as f64))
    };
    (n..=n.next_power_of_two())
        .filter_map(|m| cost(m).map(|c| (m, c)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(n.next_power_of_two(), |(m, _)| m)
}

impl FftCorrelator {
    /// Transforms `centered` (the frame minus its mean) for templates of
    /// `tw x th`. The caller has checked that the template fits.
    pub(crate) fn new(centered: ImageView<'_>, tw: usize, th: usize) -> Self {
        let (fw, fh) = (centered.width(), centered.height());
        let padded_width = fast_length(fw);
        let padded_height = fast_length(fh);
        let mut planner = FftPlanner::<f32>::new();
        let mut this = Self {
            padded_width,
            padded_height,
            out_width: fw - tw + 1,
            out_height: fh - th + 1,
            template_width: tw,
            template_height: th,
            spectrum: Vec::new(),
            row_forward: planner.plan_fft_forward(padded_width),
            row_inverse: planner.plan_fft_inverse(padded_width),
            column_forward: planner.plan_fft_forward(padded_height),
            column_inverse: planner.plan_fft_inverse(padded_height),
            scratch_pool: Mutex::new(Vec::new()),
        };
        let mut scratch = this.new_scratch(fh);
        this.transform_rows(centered, None, &mut scratch);
        let mut spectrum = vec![Complex::default(); padded_width * padded_height];
        for (block, kx0) in spectrum.chunks_mut(BLOCK * padded_height).zip((0..padded_width).step_by(BLOCK)) {
            this.transform_columns(kx0, fh, &mut scratch);
            block.copy_from_slice(&scratch.block[..block.len()]);
        }
        this.spectrum = spectrum;
        this
    }

    fn new_scratch(&self, input_height: usize) -> Scratch {
        let fft_len = [&self.row_forward, &self.row_inverse, &self.column_forward, &self.column_inverse]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        let pw = self.padded_width;
        Scratch {
            input_rows: vec![Complex::default(); input_height * pw],
            block: vec![Complex::default(); BLOCK * self.padded_height],
            output_rows: vec![Complex::default(); self.out_height * pw],
            fft: vec![Complex::default(); fft_len],
        }
    }

    fn acquire(&self) -> Scratch {
        let pooled = self.scratch_pool.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).pop();
        pooled.unwrap_or_else(|| self.new_scratch(self.template_height))
    }

    fn release(&self, scratch: Scratch) {
        self.scratch_pool.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).push(scratch);
    }

    /// Packs `a − i·b` (`b` absent means zero) into `scratch.input_rows`,
    /// zero-padded to the padded width, and transforms each row.
    fn transform_rows(&self, a: ImageView<'_>, b: Option<ImageView<'_>>, scratch: &mut Scratch) {
        let pw = self.padded_width;
        let (w, h) = (a.width(), a.height());
        for (y, row) in scratch.input_rows.chunks_exact_mut(pw).take(h).enumerate() {
            match b {
                Some(b) => {
                    for ((out, &re), &im) in row.iter_mut().zip(a.row(y)).zip(b.row(y)) {
                        *out = Complex::new(re, -im);
                    }
                }
                None => {
                    for (out, &re) in row.iter_mut().zip(a.row(y)) {
                        *out = Complex::new(re, 0.0);
                    }
                }
            }
            row[w..].fill(Complex::default());
        }
        self.row_forward.process_with_scratch(&mut scratch.input_rows[..h * pw], &mut scratch.fft);
    }

    /// Gathers columns `kx0..kx0 + BLOCK` of the first `rows` input rows into
    /// `scratch.block` (zero below), and transforms them.
    fn transform_columns(&self, kx0: usize, rows: usize, scratch: &mut Scratch) -> usize {
        let (pw, ph) = (self.padded_width, self.padded_height);
        let width = BLOCK.min(pw - kx0);
        let block = &mut scratch.block[..width * ph];
        for (c, column) in block.chunks_exact_mut(ph).enumerate() {
            for (r, v) in column[..rows].iter_mut().enumerate() {
                *v = scratch.input_rows[r * pw + kx0 + c];
            }
            column[rows..].fill(Complex::default());
        }
        self.column_forward.process_with_scratch(block, &mut scratch.fft);
        width
    }

    /// Correlates zero-mean templates `a` and (optionally) `b` with the
    /// frame. For every valid row `y` calls `sink(y, row)`, where
    /// `row[x].re` is `Σ A·I` and `row[x].im` is `Σ B·I` at `(x, y)`, both
    /// multiplied by [`FftCorrelator::scale`]'s inverse.
    pub(crate) fn correlate_pair(
        &self,
        a: &[f32],
        b: Option<&[f32]>,
        sink: &mut dyn FnMut(usize, &[Complex<f32>]),
    ) {
        let (tw, th) = (self.template_width, self.template_height);
        let area = tw * th;
        if a.len() != area || b.is_some_and(|b| b.len() != area) {
            return;
        }
        let a = ImageView::trusted(tw, th, a);
        let b = b.map(|b| ImageView::trusted(tw, th, b));
        let mut scratch = self.acquire();
        self.round_trip(a, b, &mut scratch, sink);
        self.release(scratch);
    }

    fn round_trip(
        &self,
        a: ImageView<'_>,
        b: Option<ImageView<'_>>,
        scratch: &mut Scratch,
        sink: &mut dyn FnMut(usize, &[Complex<f32>]),
    ) {
        let (pw, ph) = (self.padded_width, self.padded_height);
        self.transform_rows(a, b, scratch);
        for kx0 in (0..pw).step_by(BLOCK) {
            let width = self.transform_columns(kx0, self.template_height, scratch);
            let block = &mut scratch.block[..width * ph];
            for (t, &f) in block.iter_mut().zip(&self.spectrum[kx0 * ph..(kx0 + width) * ph]) {
                *t = f * t.conj();
            }
            self.column_inverse.process_with_scratch(block, &mut scratch.fft);
            for (y, row) in scratch.output_rows.chunks_exact_mut(pw).enumerate() {
                for (c, out) in row[kx0..kx0 + width].iter_mut().enumerate() {
                    *out = block[c * ph + y];
                }
            }
        }
        for (y, row) in scratch.output_rows.chunks_exact_mut(pw).enumerate() {
            self.row_inverse.process_with_scratch(row, &mut scratch.fft);
            sink(y, &row[..self.out_width]);
        }
    }

    /// The factor the unnormalised transforms leave on every correlation:
    /// multiply by this to get `Σ T'·I`.
    pub(crate) fn scale(&self) -> f32 {
        1.0 / (self.padded_width * self.padded_height) as f32
    }

    /// Padded transform size, `(width, height)`.
    pub(crate) fn padded_size(&self) -> (usize, usize) {
        (self.padded_width, self.padded_height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_lengths_cover_the_input_and_prefer_powers_of_two() {
        assert_eq!(fast_length(640), 640);
        assert_eq!(fast_length(480), 512);
        assert_eq!(fast_length(80), 80);
        assert_eq!(fast_length(7), 8);
        assert_eq!(fast_length(1), 2);
        assert!(fast_length(1080) >= 1080);
        for n in 2..3000 {
            let m = fast_length(n);
            assert!(m >= n && m <= n.next_power_of_two(), "{n} -> {m}");
        }
    }
}
