"""Trains the VAE of the paper's §3.3 / Fig. 6 on grasp-centred nut crops, and exports it.

    .venv-train/bin/python models/train_vae.py            # the shipped model
    .venv-train/bin/python models/train_vae.py --smoke    # tiny data, a few steps

Architecture: 1×64×64 gray input; encoder of five 4×4 stride-2 convolutions
(16, 32, 64, 128, 512 channels) with a ReLU between each pair, flattened to
2048 = 512×2×2, then two fully connected heads of size 4 (μ and log σ²);
decoder: fc 4 → 2048, view (512, 2, 2), five 4×4 stride-2 transposed
convolutions (128, 64, 32, 16, 1 channels) with a ReLU between each pair, and
a Sigmoid. The paper fixes the layer counts, the 2048-wide flattening and the
(512, 2, 2) view; the widths in between are ours, chosen narrow because the
decoder runs K = 150 times per CEM step (a 512-256-128-64-32 decoder was 3×
slower on CPU for no visible gain on these crops). Loss: per-image summed squared error plus the KL divergence to
N(0, I); Adam.

Crops come from `latentpick sim export` on the nut-only presets (they are the
crops of graspable nuts), in the paper style and the randomized style, every
crop at the templates' scale (3.4 pixels per millimetre, the manifest's
`template_pixels_per_mm`: a styled camera's crops are resampled to it);
held-out crops come from other seeds. The held_out style is never used. Writes
`models/decoder.onnx` and `models/encoder.onnx` (weights embedded, dynamic
batch), reference inputs and outputs under `models/reference/`, the figures
`models/figures/vae_reconstructions.png` and `models/figures/vae_latent_axes.png`,
and the manifest entries.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from torch import nn

from simdata import BUILD, MODELS, add_scene_arguments, data_manifest, sha256, training_data, update_manifest

LATENT = 4
SIDE = 64
# Pixels per millimetre of every crop (sim::export::TEMPLATE_PIXELS_PER_MM).
TEMPLATE_PIXELS_PER_MM = 3.4
# Channels from the image to the (512, 2, 2) bottleneck; the decoder mirrors them.
CHANNELS = (1, 16, 32, 64, 128, 512)


class Vae(nn.Module):
    """The paper's VAE: 5 conv + 4 ReLU → 2048 → μ, log σ² (4 each); fc → (512,2,2) → 5 deconv + 4 ReLU → Sigmoid."""

    def __init__(self) -> None:
        super().__init__()
        chans = list(CHANNELS)
        enc: list[nn.Module] = []
        for i in range(5):
            enc.append(nn.Conv2d(chans[i], chans[i + 1], 4, stride=2, padding=1))
            if i < 4:
                enc.append(nn.ReLU())
        self.encoder = nn.Sequential(*enc, nn.Flatten())
        self.fc_mu = nn.Linear(2048, LATENT)
        self.fc_logvar = nn.Linear(2048, LATENT)
        self.fc_decode = nn.Linear(LATENT, 2048)
        dec: list[nn.Module] = []
        rev = chans[::-1]
        for i in range(5):
            dec.append(nn.ConvTranspose2d(rev[i], rev[i + 1], 4, stride=2, padding=1))
            if i < 4:
                dec.append(nn.ReLU())
        self.decoder = nn.Sequential(*dec, nn.Sigmoid())

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(x)
        return self.fc_mu(h), self.fc_logvar(h)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.fc_decode(z).view(-1, 512, 2, 2))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        mu, logvar = self.encode(x)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        return self.decode(z), mu, logvar


class DecoderOnly(nn.Module):
    """`z` [N,4] → `image` [N,1,64,64], for export."""

    def __init__(self, vae: Vae) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.vae.decode(z)


class EncoderOnly(nn.Module):
    """`image` [N,1,64,64] → (`mu`, `logvar`) [N,4], for export."""

    def __init__(self, vae: Vae) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.vae.encode(image)


def load_crops(folder: Path) -> np.ndarray:
    """All crops of an export as float32 [N,1,64,64] in 0..1, in file-name order."""
    paths = sorted((folder / "crops").glob("*.png"))
    return np.stack([np.asarray(Image.open(p).convert("L"), np.float32) / 255.0 for p in paths])[:, None]


def loss_terms(recon: torch.Tensor, x: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor):
    """Per-image summed squared error and KL divergence, averaged over the batch."""
    sse = ((recon - x) ** 2).flatten(1).sum(1).mean()
    kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(1)).mean()
    return sse, kl


def zncc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """ZNCC of equal-size image pairs (rows of [N, …]), i.e. a 1×1 TM_CCOEFF_NORMED map each."""
    a = a.reshape(len(a), -1).astype(np.float64)
    b = b.reshape(len(b), -1).astype(np.float64)
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    return (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1) + 1e-12)


def grid(rows: list[np.ndarray], pad: int = 2) -> Image.Image:
    """Tiles rows of [k,64,64] images (0..1) into one picture."""
    cols = max(len(r) for r in rows)
    out = np.full((len(rows) * (SIDE + pad) + pad, cols * (SIDE + pad) + pad), 255, np.uint8)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            y, x = pad + i * (SIDE + pad), pad + j * (SIDE + pad)
            out[y:y + SIDE, x:x + SIDE] = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    return Image.fromarray(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_arguments(parser, "first scene seed and the training seed", "randomized-style training scenes per preset")
    parser.add_argument("--max-randomized-crops", type=int, default=4000,
                        help="at most this many randomized-style crops (a seeded draw)")
    parser.add_argument("--held-out", type=int, default=20, help="held-out scenes per preset and style")
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--init", type=Path, metavar="DIR",
                        help="start from the encoder.onnx and decoder.onnx in DIR instead of random weights")
    parser.add_argument("--work", default="yolo",
                        help="folder under models/build whose exports to train on (the detector's by default)")
    parser.add_argument("--smoke", action="store_true", help="tiny data and a few steps; writes under models/build/smoke")
    parser.add_argument("--trial", metavar="NAME",
                        help="a trial run: writes under models/build/NAME and leaves the shipped models and manifest alone")
    args = parser.parse_args()
    if args.smoke:
        args.scenes, args.held_out, args.epochs = 2, 1, 2
        args.randomized_scenes = min(args.randomized_scenes, 1)

    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(True)
    work = BUILD / ("smoke" if args.smoke else args.work)  # the same exports as the detector's
    train_dirs, val_dirs = training_data(work, args.seed, args.scenes, args.randomized_scenes, args.held_out,
                                         args.clustered_scenes, args.stacked_scenes)
    parts = [load_crops(d) for d in train_dirs]
    if len(parts) > 1 and len(parts[1]) > args.max_randomized_crops:
        keep = np.random.default_rng(args.seed).permutation(len(parts[1]))[:args.max_randomized_crops]
        parts[1] = parts[1][np.sort(keep)]
    train = np.concatenate(parts)
    held_sets = {d.name: load_crops(d) for d in val_dirs}
    held = np.concatenate(list(held_sets.values()))
    print(f"{len(train)} training crops ({' + '.join(str(len(p)) for p in parts)}), {len(held)} held-out crops",
          file=sys.stderr)

    vae = Vae()
    if args.init:
        load_onnx_weights(vae, args.init, held[:16])
    opt = torch.optim.Adam(vae.parameters(), lr=args.lr)
    data = torch.from_numpy(train)
    gen = torch.Generator().manual_seed(args.seed)
    started = time.time()
    for epoch in range(args.epochs):
        vae.train()
        order = torch.randperm(len(data), generator=gen)
        total_sse = total_kl = 0.0
        for start in range(0, len(data), args.batch):
            x = data[order[start:start + args.batch]]
            recon, mu, logvar = vae(x)
            sse, kl = loss_terms(recon, x, mu, logvar)
            opt.zero_grad()
            (sse + kl).backward()
            opt.step()
            total_sse += sse.item() * len(x)
            total_kl += kl.item() * len(x)
        if epoch % 10 == 0 or epoch == args.epochs - 1:
            print(f"epoch {epoch}: sse {total_sse / len(data):.2f} kl {total_kl / len(data):.2f} "
                  f"({time.time() - started:.0f} s)", file=sys.stderr)
    train_seconds = time.time() - started

    vae.eval()
    with torch.no_grad():
        mu, logvar = vae.encode(torch.from_numpy(held))
        recon = vae.decode(mu).numpy()
    mse = float(((recon - held) ** 2).mean())
    scores = zncc(recon, held)
    print(f"held-out reconstruction MSE {mse:.5f}, ZNCC median {np.median(scores):.3f}", file=sys.stderr)
    per_set = {}
    with torch.no_grad():
        for name, crops in held_sets.items():
            rec = vae.decode(vae.encode(torch.from_numpy(crops))[0]).numpy()
            z = zncc(rec, crops)
            per_set[name] = {"crops": len(crops), "reconstruction_zncc_median": round(float(np.median(z)), 4),
                             "reconstruction_zncc_p10": round(float(np.percentile(z, 10)), 4)}
            print(f"  {name}: ZNCC median {np.median(z):.3f}, p10 {np.percentile(z, 10):.3f}", file=sys.stderr)

    out_dir = BUILD / "smoke" if args.smoke else (BUILD / args.trial if args.trial else MODELS)
    decoder_path, encoder_path = out_dir / "decoder.onnx", out_dir / "encoder.onnx"
    export_onnx(vae, decoder_path, encoder_path)
    reference = write_reference(vae, held, out_dir / "reference", args.seed)
    write_figures(vae, held, mu.numpy(), out_dir / "figures")
    if args.smoke or args.trial:
        print(f"{'smoke' if args.smoke else 'trial'} run done: {decoder_path}, {encoder_path}", file=sys.stderr)
        return

    command = "models/train_vae.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
        if v is not None and k not in ("smoke", "trial", "work"))
    data_info = data_manifest(args.seed, args.scenes, args.randomized_scenes, args.held_out, len(train), 0,
                              args.clustered_scenes, args.stacked_scenes)
    data_info.pop("train_boxes")
    data_info.pop("train_frames")
    data_info.update({"train_crops": len(train), "held_out_crops": len(held)})
    held_out = {"reconstruction_mse": round(mse, 6),
                "reconstruction_zncc_median": round(float(np.median(scores)), 4),
                "reconstruction_zncc_p10": round(float(np.percentile(scores, 10)), 4),
                "latent_mu_std": [round(float(s), 3) for s in mu.numpy().std(0)],
                "per_set": per_set}
    common = {"architecture": f"paper §3.3 / Fig. 6 VAE, 4-D latent, 4x4 stride-2 convolutions, channels {list(CHANNELS)}", "command": command, "data": data_info,
              "held_out": held_out, "train_seconds": round(train_seconds), "reference": reference}
    if args.init:
        common["init"] = {"from": str(args.init), "encoder_sha256": sha256(args.init / "encoder.onnx"),
                          "decoder_sha256": sha256(args.init / "decoder.onnx")}
    update_manifest("decoder", {
        "path": "decoder.onnx", "sha256": sha256(decoder_path),
        "inputs": [{"name": "z", "shape": ["N", LATENT], "type": "float32"}],
        "outputs": [{"name": "image", "shape": ["N", 1, SIDE, SIDE], "type": "float32", "layout": "gray 0..1"}],
        "template_pixels_per_mm": TEMPLATE_PIXELS_PER_MM,
        **common})
    update_manifest("encoder", {
        "path": "encoder.onnx", "sha256": sha256(encoder_path),
        "inputs": [{"name": "image", "shape": ["N", 1, SIDE, SIDE], "type": "float32", "layout": "gray 0..1"}],
        "outputs": [{"name": "mu", "shape": ["N", LATENT], "type": "float32"},
                    {"name": "logvar", "shape": ["N", LATENT], "type": "float32"}],
        **common})


def load_onnx_weights(vae: Vae, folder: Path, probe: np.ndarray) -> None:
    """Sets `vae`'s weights from an earlier export's encoder.onnx and decoder.onnx in `folder`.

    Raises if a weight is missing or misshapen, or if the loaded network's
    μ for `probe` differs from ONNX Runtime's by more than 1e-4.
    """
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    state = vae.state_dict()
    loaded = set()
    for part in ("encoder", "decoder"):
        for init in onnx.load(str(folder / f"{part}.onnx")).graph.initializer:
            key = init.name.removeprefix("vae.")
            value = torch.from_numpy(numpy_helper.to_array(init).copy())
            if key not in state or state[key].shape != value.shape:
                raise SystemExit(f"{folder / part}.onnx: {init.name} does not fit this VAE")
            state[key].copy_(value)
            loaded.add(key)
    missing = set(state) - loaded
    if missing:
        raise SystemExit(f"{folder}: no weights for {sorted(missing)}")
    session = ort.InferenceSession(str(folder / "encoder.onnx"), providers=["CPUExecutionProvider"])
    theirs = session.run(["mu"], {"image": probe})[0]
    with torch.no_grad():
        ours = vae.encode(torch.from_numpy(probe))[0].numpy()
    gap = float(np.abs(ours - theirs).max())
    print(f"warm start from {folder}: μ within {gap:.1e} of ONNX Runtime", file=sys.stderr)
    if gap > 1e-4:
        raise SystemExit(f"the loaded VAE differs from {folder}'s export by {gap}")


def export_onnx(vae: Vae, decoder_path: Path, encoder_path: Path) -> None:
    """Exports decoder and encoder with a dynamic batch axis and the weights inside each file."""
    decoder_path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(DecoderOnly(vae), (torch.zeros(2, LATENT),), str(decoder_path),
                      input_names=["z"], output_names=["image"], opset_version=17,
                      dynamic_axes={"z": {0: "N"}, "image": {0: "N"}}, dynamo=False)
    torch.onnx.export(EncoderOnly(vae), (torch.zeros(2, 1, SIDE, SIDE),), str(encoder_path),
                      input_names=["image"], output_names=["mu", "logvar"], opset_version=17,
                      dynamic_axes={"image": {0: "N"}, "mu": {0: "N"}, "logvar": {0: "N"}}, dynamo=False)


def write_reference(vae: Vae, held: np.ndarray, ref_dir: Path, seed: int) -> dict:
    """Saves a few latents and crops with the exported models' outputs (run by ONNX Runtime)."""
    import onnxruntime as ort

    ref_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    z = np.concatenate([np.zeros((1, LATENT)), rng.standard_normal((7, LATENT))]).astype(np.float32)
    crops = held[:: max(1, len(held) // 6)][:6].astype(np.float32)
    decoder = ort.InferenceSession(str(ref_dir.parent / "decoder.onnx"), providers=["CPUExecutionProvider"])
    encoder = ort.InferenceSession(str(ref_dir.parent / "encoder.onnx"), providers=["CPUExecutionProvider"])
    (images,) = decoder.run(None, {"z": z})
    mu, logvar = encoder.run(None, {"image": crops})
    with torch.no_grad():  # the export must agree with PyTorch
        assert np.abs(vae.decode(torch.from_numpy(z)).numpy() - images).max() < 1e-4
    np.save(ref_dir / "decoder_z.npy", z)
    np.save(ref_dir / "decoder_image.npy", images.astype(np.float32))
    np.save(ref_dir / "encoder_image.npy", crops)
    np.save(ref_dir / "encoder_mu.npy", mu.astype(np.float32))
    np.save(ref_dir / "encoder_logvar.npy", logvar.astype(np.float32))
    names = ["decoder_z", "decoder_image", "encoder_image", "encoder_mu", "encoder_logvar"]
    return {n: f"reference/{n}.npy" for n in names}


def write_figures(vae: Vae, held: np.ndarray, mu: np.ndarray, fig_dir: Path) -> None:
    """Held-out crops over their reconstructions; decodes along each latent axis (paper Fig. 10)."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    pick = np.linspace(0, len(held) - 1, 12).astype(int)
    with torch.no_grad():
        recon = vae.decode(torch.from_numpy(mu[pick])).numpy()
        rows = [held[pick, 0], recon[:, 0]]
        pick2 = np.linspace(0, len(held) - 1, 24).astype(int)[1::2]
        rows += [held[pick2, 0], vae.decode(torch.from_numpy(mu[pick2])).numpy()[:, 0]]
        grid(rows).save(fig_dir / "vae_reconstructions.png")
        steps = np.linspace(-3, 3, 13, dtype=np.float32)
        axes = []
        for axis in range(LATENT):
            z = np.zeros((len(steps), LATENT), np.float32)
            z[:, axis] = steps
            axes.append(vae.decode(torch.from_numpy(z)).numpy()[:, 0])
        grid(axes).save(fig_dir / "vae_latent_axes.png")


if __name__ == "__main__":
    main()
