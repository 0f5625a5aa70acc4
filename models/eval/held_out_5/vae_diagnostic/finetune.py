"""Diagnostic, not a shipped model: does the VAE fail the fifth held-out family for want of data?

Exports grasp crops of `poses`, `overlap` and `lighting` from training-range seeds
1 400 000.. (40 scenes per preset of `held_out_5` and of `randomized`, 20 of
`paper`), fine-tunes the shipped VAE (`models/encoder.onnx`, `decoder.onnx`) on
all of them for a few epochs, and writes a copy of `models/` with the new VAE
(and its digests in the manifest) under OUT/models, for
`latentpick eval generalization --models OUT/models`. Training on the family
ends its use as a held-out test for this model only; nothing here is shipped.

    .venv-train/bin/python models/eval/held_out_5/vae_diagnostic/finetune.py target/release/latentpick OUT [EPOCHS]
"""
import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO / "models"))
from train_vae import Vae, export_onnx, load_crops, load_onnx_weights, loss_terms  # noqa: E402

SEED = 1_400_000
SCENES = {"held_out_5": 40, "randomized": 40, "paper": 20}


def main() -> None:
    binary, out = sys.argv[1], Path(sys.argv[2])
    epochs = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    torch.manual_seed(0)
    crops = []
    for style, count in SCENES.items():
        folder = out / "crops" / style
        subprocess.run([binary, "sim", "export", "--presets", "poses,overlap,lighting", "--seed", str(SEED),
                        "--count", str(count), "--style", style, "--out", str(folder)],
                       check=True, stdout=subprocess.DEVNULL)
        crops.append(load_crops(folder))
        print(f"{style}: {len(crops[-1])} crops", flush=True)
    x = torch.from_numpy(np.concatenate(crops))
    vae = Vae()
    load_onnx_weights(vae, REPO / "models", x[:8].numpy())
    opt = torch.optim.Adam(vae.parameters(), lr=5e-4)
    for epoch in range(epochs):
        order, total = torch.randperm(len(x)), 0.0
        for i in range(0, len(x), 64):
            batch = x[order[i:i + 64]]
            recon, mu, logvar = vae(batch)
            sse, kl = loss_terms(recon, batch, mu, logvar)
            opt.zero_grad()
            (sse + kl).backward()
            opt.step()
            total += float((sse + kl).detach()) * len(batch)
        print(f"epoch {epoch}: loss {total / len(x):.2f}", flush=True)
    models = out / "models"
    shutil.rmtree(models, ignore_errors=True)
    shutil.copytree(REPO / "models", models, ignore=shutil.ignore_patterns("eval", "build", "figures"))
    vae.eval()
    export_onnx(vae, models / "decoder.onnx", models / "encoder.onnx")
    manifest = json.loads((models / "manifest.json").read_text())
    for entry in manifest["models"] if isinstance(manifest.get("models"), list) else []:
        if entry.get("path") in ("decoder.onnx", "encoder.onnx"):
            entry["sha256"] = hashlib.sha256((models / entry["path"]).read_bytes()).hexdigest()
    (models / "manifest.json").write_text(json.dumps(manifest, indent=2))
    print(f"wrote {models}")


if __name__ == "__main__":
    main()
