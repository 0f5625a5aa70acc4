//! Cross-correlation through the frame's spectrum, shared by every template.
//!
//! The frame (mean removed) is transformed once at (padded) frame size and
//! kept in column-major layout. Each template is zero-padded to the same
//! size, transformed, multiplied by the conjugate, and transformed back;
//! positions where the template fits inside the frame never wrap around,
//! so valid mode needs no extra padding. Rows are real FFTs (realfft),
//! columns complex FFTs (rustfft); blocked transposes keep both contiguous.

use std::sync::{Arc, Mutex};

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::image::ImageView;

/// Side of the square tiles the transposes copy.
const TILE: usize = 16;

/// The frame's spectrum and FFT plans for one frame and template size.
pub(crate) struct FftCorrelator {
    padded_width: usize,
    padded_height: usize,
    spectrum_width: usize,
    out_width: usize,
    out_height: usize,
    template_width: usize,
    template_height: usize,
    /// Column-major: `spectrum[kx * padded_height + ky]`.
    spectrum: Vec<Complex<f32>>,
    row_forward: Arc<dyn RealToComplex<f32>>,
    row_inverse: Arc<dyn ComplexToReal<f32>>,
    column_forward: Arc<dyn Fft<f32>>,
    column_inverse: Arc<dyn Fft<f32>>,
    scratch_pool: Mutex<Vec<Scratch>>,
}

/// Buffers one template's correlation needs; pooled so threads reuse them.
struct Scratch {
    real_row: Vec<f32>,
    rows: Vec<Complex<f32>>,
    columns: Vec<Complex<f32>>,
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

/// The smallest even length ≥ `n` whose only prime factors are 2, 3 and 5.
pub(crate) fn fast_length(n: usize) -> usize {
    let mut m = n.max(2);
    loop {
        let mut r = m;
        for p in [2, 3, 5] {
            while r % p == 0 {
                r /= p;
            }
        }
        if r == 1 && m % 2 == 0 {
            return m;
        }
        m += 1;
    }
}

/// `dst[c * dst_stride + r] = src[r * src_stride + c]` for the given extent.
fn transpose(
    src: &[Complex<f32>],
    src_stride: usize,
    rows: usize,
    cols: usize,
    dst: &mut [Complex<f32>],
    dst_stride: usize,
) {
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for r in r0..(r0 + TILE).min(rows) {
                for c in c0..(c0 + TILE).min(cols) {
                    dst[c * dst_stride + r] = src[r * src_stride + c];
                }
            }
        }
    }
}

impl FftCorrelator {
    /// Transforms `centered` (the frame minus its mean) for templates of
    /// `tw x th`. The caller has checked that the template fits.
    pub(crate) fn new(centered: ImageView<'_>, tw: usize, th: usize) -> Self {
        let (fw, fh) = (centered.width(), centered.height());
        let padded_width = fast_length(fw);
        let padded_height = fast_length(fh);
        let spectrum_width = padded_width / 2 + 1;
        let mut real_planner = RealFftPlanner::<f32>::new();
        let mut planner = FftPlanner::<f32>::new();
        let mut this = Self {
            padded_width,
            padded_height,
            spectrum_width,
            out_width: fw - tw + 1,
            out_height: fh - th + 1,
            template_width: tw,
            template_height: th,
            spectrum: Vec::new(),
            row_forward: real_planner.plan_fft_forward(padded_width),
            row_inverse: real_planner.plan_fft_inverse(padded_width),
            column_forward: planner.plan_fft_forward(padded_height),
            column_inverse: planner.plan_fft_inverse(padded_height),
            scratch_pool: Mutex::new(Vec::new()),
        };
        let mut scratch = this.new_scratch();
        this.forward(centered, &mut scratch);
        this.spectrum = scratch.columns.clone();
        this.release(scratch);
        this
    }

    fn new_scratch(&self) -> Scratch {
        let fft_len = self
            .row_forward
            .get_scratch_len()
            .max(self.row_inverse.get_scratch_len())
            .max(self.column_forward.get_inplace_scratch_len())
            .max(self.column_inverse.get_inplace_scratch_len());
        let area = self.spectrum_width * self.padded_height;
        Scratch {
            real_row: vec![0.0; self.padded_width],
            rows: vec![Complex::default(); area],
            columns: vec![Complex::default(); area],
            fft: vec![Complex::default(); fft_len],
        }
    }

    fn acquire(&self) -> Scratch {
        let pooled = self.scratch_pool.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).pop();
        pooled.unwrap_or_else(|| self.new_scratch())
    }

    fn release(&self, scratch: Scratch) {
        self.scratch_pool.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).push(scratch);
    }

    /// 2-D forward transform of `image` (top-left aligned, zero-padded) into
    /// `scratch.columns`, column-major.
    fn forward(&self, image: ImageView<'_>, scratch: &mut Scratch) {
        let (sw, ph) = (self.spectrum_width, self.padded_height);
        let rows = image.height();
        for y in 0..rows {
            let real = &mut scratch.real_row;
            real[..image.width()].copy_from_slice(image.row(y));
            real[image.width()..].fill(0.0);
            let out = &mut scratch.rows[y * sw..(y + 1) * sw];
            // Lengths match the plan by construction, so this cannot fail.
            let _ = self.row_forward.process_with_scratch(real, out, &mut scratch.fft);
        }
        transpose(&scratch.rows, sw, rows, sw, &mut scratch.columns, ph);
        for column in scratch.columns.chunks_exact_mut(ph) {
            column[rows..].fill(Complex::default());
        }
        self.column_forward.process_with_scratch(&mut scratch.columns, &mut scratch.fft);
    }

    /// Calls `sink(y, numerators)` for every valid row, where numerators are
    /// `Σ T'·I` at each position of that row. `template` is zero-mean.
    pub(crate) fn correlate(&self, template: &[f32], sink: &mut dyn FnMut(usize, &[f32])) {
        let mut scratch = self.acquire();
        let view = ImageView::new(self.template_width, self.template_height, template);
        if let Ok(view) = view {
            self.correlate_with(view, &mut scratch, sink);
        }
        self.release(scratch);
    }

    fn correlate_with(
        &self,
        template: ImageView<'_>,
        scratch: &mut Scratch,
        sink: &mut dyn FnMut(usize, &[f32]),
    ) {
        let (sw, ph) = (self.spectrum_width, self.padded_height);
        self.forward(template, scratch);
        for (t, &f) in scratch.columns.iter_mut().zip(&self.spectrum) {
            *t = f * t.conj();
        }
        self.column_inverse.process_with_scratch(&mut scratch.columns, &mut scratch.fft);
        transpose(&scratch.columns, ph, sw, self.out_height, &mut scratch.rows, sw);
        let scale = 1.0 / (self.padded_width * ph) as f32;
        for y in 0..self.out_height {
            let row = &mut scratch.rows[y * sw..(y + 1) * sw];
            // The output is real, so DC and Nyquist are real up to rounding.
            row[0].im = 0.0;
            row[sw - 1].im = 0.0;
            let real = &mut scratch.real_row;
            let _ = self.row_inverse.process_with_scratch(row, real, &mut scratch.fft);
            let valid = &mut real[..self.out_width];
            for v in valid.iter_mut() {
                *v *= scale;
            }
            sink(y, valid);
        }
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
    fn fast_lengths_are_smooth_and_even() {
        assert_eq!(fast_length(640), 640);
        assert_eq!(fast_length(480), 480);
        assert_eq!(fast_length(7), 8);
        assert_eq!(fast_length(1), 2);
        assert_eq!(fast_length(1080), 1080);
        assert_eq!(fast_length(1081), 1152);
        assert_eq!(fast_length(77), 80);
    }
}
