#!/usr/bin/env python3
"""Cross-check latentpick's ZNCC against OpenCV's TM_CCOEFF_NORMED.

Writes seeded 8-bit frames and templates as PNG, runs
`latentpick match --map-out` on each with every method, and compares the
score maps with cv2.matchTemplate and with an exact float64 oracle (numpy
FFT and integral images). Fails when ours differs from the exact value by
> 1e-4, or from OpenCV by more than 1e-4 plus OpenCV's own distance from the
exact value on that case: OpenCV's float32 arithmetic strays up to about
1e-4 from the exact value on small templates (how far depends on the SIMD
path its build takes on the CPU at hand), so the report shows both.

Usage: crosscheck.py path/to/latentpick [--seed N]
"""

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

TOLERANCE = 1e-4


def smooth_texture(rng, height, width):
    """Blobs and gradients with noise, like a lit bin; values 0..255."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    image = 80 + 40 * np.sin(x * rng.uniform(0.02, 0.2)) * np.cos(y * rng.uniform(0.02, 0.2))
    for _ in range(max(1, width * height // 4000)):
        cx, cy, r = rng.uniform(0, width), rng.uniform(0, height), rng.uniform(5, 25)
        image += 90 * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * r * r))
    image += rng.normal(0, 6, size=image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


def exact_zncc(frame, template):
    """TM_CCOEFF_NORMED in float64: FFT correlation and integral images."""
    f = frame.astype(np.float64)
    t = template.astype(np.float64)
    th, tw = t.shape
    fh, fw = f.shape
    tc = t - t.mean()
    spectrum = np.fft.rfft2(f) * np.conj(np.fft.rfft2(tc, s=f.shape))
    numerator = np.fft.irfft2(spectrum, s=f.shape)[: fh - th + 1, : fw - tw + 1]

    def window_sums(a):
        c = np.pad(a.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
        return c[th:, tw:] - c[:-th, tw:] - c[th:, :-tw] + c[:-th, :-tw]

    n = th * tw
    s1, s2 = window_sums(f), window_sums(f * f)
    variance = np.maximum(s2 - s1 * s1 / n, 0.0)
    denominator = np.sqrt(variance * (tc * tc).sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        score = np.where(denominator > 1e-6 * n, numerator / denominator, 0.0)
    return np.clip(score, -1.0, 1.0)


def cases(rng):
    """(name, frame, template) triples covering the shapes the service uses."""
    frame = smooth_texture(rng, 480, 640)
    cut = frame[200:264, 300:364].astype(np.int16) + rng.integers(-8, 9, size=(64, 64))
    yield "640x480 frame, noisy cut 64x64", frame, np.clip(cut, 0, 255).astype(np.uint8)
    yield "640x480 frame, foreign 64x64", frame, smooth_texture(rng, 64, 64)
    window = smooth_texture(rng, 80, 80)
    yield "80x80 window, 64x64", window, smooth_texture(rng, 64, 64)
    crop = smooth_texture(rng, 64, 64)
    yield "64x64 crop, 64x64", crop, np.clip(crop.astype(np.int16) + 20, 0, 255).astype(np.uint8)
    flat = smooth_texture(rng, 120, 160)
    flat[20:100, 30:120] = 97
    yield "flat region 160x120, 24x24", flat, smooth_texture(rng, 24, 24)
    yield "320x240 frame, 64x64", smooth_texture(rng, 240, 320), smooth_texture(rng, 64, 64)
    for i in range(6):
        fh, fw = int(rng.integers(20, 120)), int(rng.integers(20, 160))
        th, tw = int(rng.integers(4, fh + 1)), int(rng.integers(4, fw + 1))
        yield f"random {i}: {fw}x{fh}, {tw}x{th}", smooth_texture(rng, fh, fw), smooth_texture(rng, th, tw)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("binary", type=Path, help="the latentpick executable")
    parser.add_argument("--seed", type=int, default=20261213)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    passed = failed = 0
    worst = worst_exact = worst_opencv = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, frame, template in cases(rng):
            cv2.imwrite(str(tmp / "frame.png"), frame)
            cv2.imwrite(str(tmp / "template.png"), template)
            expected = cv2.matchTemplate(frame, template, cv2.TM_CCOEFF_NORMED)
            exact = exact_zncc(frame, template)
            opencv_error = float(np.max(np.abs(expected - exact)))
            worst_opencv = max(worst_opencv, opencv_error)
            for method in ("auto", "fft", "direct"):
                out = tmp / "map.npy"
                subprocess.run(
                    [str(args.binary), "match", "--frame", str(tmp / "frame.png"),
                     "--template", str(tmp / "template.png"), "--method", method,
                     "--map-out", str(out)],
                    check=True, stdout=subprocess.DEVNULL)
                got = np.load(out)
                if got.shape != expected.shape:
                    print(f"FAIL {name} [{method}]: shape {got.shape} != {expected.shape}")
                    failed += 1
                    continue
                diff = float(np.max(np.abs(got.astype(np.float64) - expected)))
                diff_exact = float(np.max(np.abs(got.astype(np.float64) - exact)))
                worst, worst_exact = max(worst, diff), max(worst_exact, diff_exact)
                ok = diff <= TOLERANCE + opencv_error and diff_exact <= TOLERANCE
                passed += ok
                failed += not ok
                print(f"{'ok  ' if ok else 'FAIL'} {name} [{method}]: "
                      f"max |ours - opencv| = {diff:.2e}, max |ours - exact| = {diff_exact:.2e}, "
                      f"max |opencv - exact| = {opencv_error:.2e}")
    print(f"worst: |ours - opencv| {worst:.2e}, |ours - exact| {worst_exact:.2e}, "
          f"|opencv - exact| {worst_opencv:.2e} (tolerance {TOLERANCE:.0e})")
    print(f"opencv: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
