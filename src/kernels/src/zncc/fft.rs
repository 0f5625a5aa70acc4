//! Cross-correlation through the frame's spectrum, shared by every template.
//!
//! **Overlap-save in bands.** The frame is cut into horizontal bands of
//! `band_height` rows (a fast FFT length near twice the template height),
//! overlapping by `template_height − 1` rows, so each band yields
//! `band_height − template_height + 1` rows of valid scores that never wrap
//! around. Every band's spectrum is computed once per frame. A template's
//! spectrum is then needed at band size only, and one band's buffers fit in
//! L2. The cost model in [`BandPlan::choose`] falls back to a single band
//! (the plain whole-frame transform) where that is cheaper.
//!
//! **Pairs.** Two real templates `A` and `B` are packed as `A − iB` and go
//! through one complex round trip: the real part of the result is `A`'s
//! correlation and the imaginary part `B`'s. At these sizes one complex
//! transform costs less than two real ones.

use std::sync::{Arc, Mutex};

use num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::image::ImageView;

/// Side of the square tiles the transposes copy.
const TILE: usize = 16;

/// Columns of a band multiplied and inverse-transformed together: 16 columns
/// of 128 values are 16 KiB and stay in L1 until they are scattered to rows.
const BLOCK: usize = 16;

/// Relative cost of one FFT of length `len` (`len · log₂ len`, 15 % more
/// per factor of 3 or 5: powers of two run rustfft's fastest kernels), or
/// `None` when `len` has other prime factors.
fn transform_cost(len: usize) -> Option<f64> {
    let mut r = len;
    let mut odd_factors = 0;
    for p in [3, 5] {
        while r.is_multiple_of(p) {
            r /= p;
            odd_factors += 1;
        }
    }
    (len >= 2 && r.is_power_of_two())
        .then(|| len as f64 * (len as f64).log2() * (1.0 + 0.15 * f64::from(odd_factors)))
}

/// The length ≥ `n` (and ≥ 2) that is cheapest by [`transform_cost`]:
/// 480 → 512, 640 → 640, 80 → 80.
pub(crate) fn fast_length(n: usize) -> usize {
    let n = n.max(2);
    (n..=n.next_power_of_two())
        .filter_map(|m| transform_cost(m).map(|c| (m, c)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(n.next_power_of_two(), |(m, _)| m)
}

/// How the frame's height is cut into bands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct BandPlan {
    /// FFT length along columns.
    pub(crate) band_height: usize,
    /// Valid output rows each band yields.
    pub(crate) rows_per_band: usize,
    /// Number of bands.
    pub(crate) bands: usize,
}

impl BandPlan {
    /// The cheapest plan for `out_height` valid rows of a `template_height`
    /// template in a `frame_height` frame: column transforms cost
    /// `(1 + bands) · cost(band_height)` per template column (one forward at
    /// band size, one inverse per band); row transforms do not depend on it.
    pub(crate) fn choose(frame_height: usize, template_height: usize, out_height: usize) -> Self {
        let whole = fast_length(frame_height);
        let plan = |band_height: usize| {
            let rows_per_band = band_height - template_height + 1;
            BandPlan { band_height, rows_per_band, bands: out_height.div_ceil(rows_per_band) }
        };
        let cost = |p: &BandPlan| transform_cost(p.band_height).map(|c| c * (1 + p.bands) as f64);
        (template_height.max(2)..whole)
            .filter(|&h| h >= template_height && transform_cost(h).is_some())
            .map(plan)
            .chain(std::iter::once(plan(whole)))
            .filter_map(|p| cost(&p).map(|c| (p, c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(plan(whole), |(p, _)| p)
    }
}

/// The frame's band spectra and FFT plans for one frame and template size.
pub(crate) struct FftCorrelator {
    padded_width: usize,
    plan: BandPlan,
    out_width: usize,
    out_height: usize,
    template_width: usize,
    template_height: usize,
    /// Per band, column-major: `band_spectra[b][kx * band_height + ky]`.
    band_spectra: Vec<Vec<Complex<f32>>>,
    row_forward: Arc<dyn Fft<f32>>,
    row_inverse: Arc<dyn Fft<f32>>,
    column_forward: Arc<dyn Fft<f32>>,
    column_inverse: Arc<dyn Fft<f32>>,
    scratch_pool: Mutex<Vec<Scratch>>,
}

/// Buffers one pair's correlation needs; pooled so threads reuse them.
struct Scratch {
    /// Row-transformed input rows, `band_height x padded_width`.
    rows: Vec<Complex<f32>>,
    /// The template pair's spectrum at band size, column-major.
    template: Vec<Complex<f32>>,
    /// One block of a band's product and its inverse, column-major.
    block: Vec<Complex<f32>>,
    fft: Vec<Complex<f32>>,
}

impl std::fmt::Debug for FftCorrelator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftCorrelator")
            .field("padded_width", &self.padded_width)
            .field("plan", &self.plan)
            .finish_non_exhaustive()
    }
}

/// `dst[c * dst_stride + r] = src[r * src_stride + c]` for `rows x cols`.
fn transpose(
    src: &[Complex<f32>],
    src_stride: usize,
    rows: usize,
    cols: usize,
    dst: &mut [Complex<f32>],
    dst_stride: usize,
) {
    for r0 in (0..rows).step_by(TILE) {
        let r1 = (r0 + TILE).min(rows);
        for c0 in (0..cols).step_by(TILE) {
            let c1 = (c0 + TILE).min(cols);
            for r in r0..r1 {
                let src_row = &src[r * src_stride + c0..r * src_stride + c1];
                for (c, &v) in (c0..c1).zip(src_row) {
                    dst[c * dst_stride + r] = v;
                }
            }
        }
    }
}

/// `out[i] = f[i] · conj(t[i])`, on interleaved `f32` pairs, which LLVM
/// vectorises better than `Complex`'s `Mul`.
fn multiply_conjugate(out: &mut [Complex<f32>], f: &[Complex<f32>], t: &[Complex<f32>]) {
    let out: &mut [f32] = bytemuck::cast_slice_mut(out);
    let (f, t): (&[f32], &[f32]) = (bytemuck::cast_slice(f), bytemuck::cast_slice(t));
    let ((out, _), (f, _), (t, _)) = (out.as_chunks_mut::<2>(), f.as_chunks::<2>(), t.as_chunks::<2>());
    for ((p, &[fr, fi]), &[tr, ti]) in out.iter_mut().zip(f).zip(t) {
        *p = [fr * tr + fi * ti, fi * tr - fr * ti];
    }
}

impl FftCorrelator {
    /// Transforms every band of `centered` (the frame minus its mean) for
    /// templates of `tw x th`. The caller has checked that the template fits.
    pub(crate) fn new(centered: ImageView<'_>, tw: usize, th: usize) -> Self {
        let (fw, fh) = (centered.width(), centered.height());
        let out_height = fh - th + 1;
        let plan = BandPlan::choose(fh, th, out_height);
        let padded_width = fast_length(fw);
        let mut planner = FftPlanner::<f32>::new();
        let mut this = Self {
            padded_width,
            plan,
            out_width: fw - tw + 1,
            out_height,
            template_width: tw,
            template_height: th,
            band_spectra: Vec::with_capacity(plan.bands),
            row_forward: planner.plan_fft_forward(padded_width),
            row_inverse: planner.plan_fft_inverse(padded_width),
            column_forward: planner.plan_fft_forward(plan.band_height),
            column_inverse: planner.plan_fft_inverse(plan.band_height),
            scratch_pool: Mutex::new(Vec::new()),
        };
        let mut scratch = this.new_scratch();
        for band in 0..plan.bands {
            let top = band * plan.rows_per_band;
            let rows = plan.band_height.min(fh - top);
            let pixels = &centered.pixels()[top * fw..(top + rows) * fw];
            this.forward(ImageView::trusted(fw, rows, pixels), None, &mut scratch);
            this.band_spectra.push(scratch.template.clone());
        }
        this.release(scratch);
        this
    }

    fn new_scratch(&self) -> Scratch {
        let fft_len = [&self.row_forward, &self.row_inverse, &self.column_forward, &self.column_inverse]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        let area = self.padded_width * self.plan.band_height;
        Scratch {
            rows: vec![Complex::default(); area],
            template: vec![Complex::default(); area],
            block: vec![Complex::default(); BLOCK * self.plan.band_height],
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

    /// 2-D forward transform at band size of `a − i·b` (`b` absent means
    /// zero; top-left aligned, zero-padded) into `scratch.template`.
    fn forward(&self, a: ImageView<'_>, b: Option<ImageView<'_>>, scratch: &mut Scratch) {
        let (pw, bh) = (self.padded_width, self.plan.band_height);
        let (w, h) = (a.width(), a.height());
        for (y, row) in scratch.rows.chunks_exact_mut(pw).take(h).enumerate() {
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
        self.row_forward.process_with_scratch(&mut scratch.rows[..h * pw], &mut scratch.fft);
        transpose(&scratch.rows, pw, h, pw, &mut scratch.template, bh);
        for column in scratch.template.chunks_exact_mut(bh) {
            column[h..].fill(Complex::default());
        }
        self.column_forward.process_with_scratch(&mut scratch.template, &mut scratch.fft);
    }

    /// Correlates zero-mean templates `a` and (optionally) `b` with the
    /// frame. For every valid row `y`, in order, calls `sink(y, row)`, where
    /// `row[x].re` is `Σ A·I` and `row[x].im` is `Σ B·I` at `(x, y)`, both
    /// divided by [`FftCorrelator::scale`].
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
        let (pw, bh) = (self.padded_width, self.plan.band_height);
        self.forward(a, b, scratch);
        for (band, spectrum) in self.band_spectra.iter().enumerate() {
            let top = band * self.plan.rows_per_band;
            let rows = self.plan.rows_per_band.min(self.out_height - top);
            for kx0 in (0..pw).step_by(BLOCK) {
                let span = kx0 * bh..(kx0 + BLOCK).min(pw) * bh;
                let block = &mut scratch.block[..span.len()];
                multiply_conjugate(block, &spectrum[span.clone()], &scratch.template[span]);
                self.column_inverse.process_with_scratch(block, &mut scratch.fft);
                let width = block.len() / bh;
                for (j, row) in scratch.rows.chunks_exact_mut(pw).take(rows).enumerate() {
                    for (c, out) in row[kx0..kx0 + width].iter_mut().enumerate() {
                        *out = block[c * bh + j];
                    }
                }
            }
            for (j, row) in scratch.rows.chunks_exact_mut(pw).take(rows).enumerate() {
                self.row_inverse.process_with_scratch(row, &mut scratch.fft);
                sink(top + j, &row[..self.out_width]);
            }
        }
    }

    /// The factor the unnormalised transforms leave on every correlation:
    /// multiply by this to get `Σ T'·I`.
    pub(crate) fn scale(&self) -> f32 {
        1.0 / (self.padded_width * self.plan.band_height) as f32
    }

    /// Transform size of one band, `(width, height)`.
    pub(crate) fn padded_size(&self) -> (usize, usize) {
        (self.padded_width, self.plan.band_height)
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
        for n in 2..3000 {
            let m = fast_length(n);
            assert!(m >= n && m <= n.next_power_of_two(), "{n} -> {m}");
        }
    }

    #[test]
    fn band_plans_cover_every_row() {
        let p = BandPlan::choose(480, 64, 417);
        assert_eq!((p.band_height, p.rows_per_band, p.bands), (128, 65, 7));
        assert_eq!(BandPlan::choose(80, 64, 17).bands, 1);
        for (fh, th) in [(480, 64), (1080, 64), (240, 64), (64, 64), (30, 4), (100, 99), (7, 1)] {
            let out = fh - th + 1;
            let p = BandPlan::choose(fh, th, out);
            assert!(p.band_height >= th && p.rows_per_band >= 1);
            assert!(p.bands * p.rows_per_band >= out, "{fh} {th}: {p:?}");
            assert!(p.band_height <= fast_length(fh));
        }
    }
}
