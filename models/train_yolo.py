"""Trains the detector: YOLOv8n from `yolov8n.yaml` (no pretrained weights), one class `nut`.

    .venv-train/bin/python models/train_yolo.py            # the first training of the shipped model's chain
                                                           # (models/README.md lists the --init steps after it)
    .venv-train/bin/python models/train_yolo.py --smoke    # tiny data, one epoch
    .venv-train/bin/python models/train_yolo.py --reexport --export-imgsz 320 416
        # the shipped weights again, exported for another input size (no training)

Training frames come from the nut-only presets (no coins, no washers: the
detector never sees the distractors, as in the paper), in the paper style and
in the randomized style (perspective camera, random lights, floors, finishes
and camera effects; see src/sim/src/look.rs); the validation frames use other
seeds of the same presets and styles. The held_out style is never used here.
Writes `models/detector.onnx`, its reference input and outputs under
`models/reference/`, and its manifest entry.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")  # never reach a model hub
os.environ.setdefault("YOLO_VERBOSE", "False")

import numpy as np  # noqa: E402

from simdata import (BUILD, HELD_OUT_SEED, MODELS, NUT_ONLY_PRESETS, add_scene_arguments, data_manifest,  # noqa: E402
                     export, sha256, training_data, update_manifest)


def add_records(train_dir: Path, trials: list[Path], include_unreviewed: bool) -> int:
    """Copies the frames of cell trial folders into the training set.

    A trial folder (written by latentpick-cell, see src/cell/src/record.rs)
    holds `frames.jsonl`, `images/<seq>.png` and YOLO `labels/<seq>.txt`.
    Only frames a person marked `"reviewed": true` are taken, unless
    `include_unreviewed` (the cell's pseudo-labels as they are).
    """
    import json

    added = 0
    for trial in trials:
        frames = trial / "frames.jsonl"
        if not frames.exists():
            raise SystemExit(f"{trial}: no frames.jsonl (not a latentpick-cell trial folder)")
        for line in frames.read_text().splitlines():
            if not line.strip():
                continue
            frame = json.loads(line)
            if not (frame.get("reviewed") or include_unreviewed):
                continue
            image = trial / frame["image"]
            label = trial / "labels" / (Path(frame["image"]).stem + ".txt")
            if not image.exists() or not label.exists():
                raise SystemExit(f"{trial}: frame {frame.get('seq')} lacks its image or labels")
            stem = f"record_{trial.name}_{image.stem}"
            shutil.copyfile(image, train_dir / "images" / f"{stem}.png")
            shutil.copyfile(label, train_dir / "labels" / f"{stem}.txt")
            added += 1
    return added


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_arguments(parser, "first scene seed and the training seed", "randomized-style training scenes per preset")
    parser.add_argument("--held-out", type=int, default=20, help="validation scenes per preset and style")
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--degrees", type=float, default=0.0, help="ultralytics' random rotation, degrees")
    parser.add_argument("--scale", type=float, default=0.5, help="ultralytics' random scale gain")
    parser.add_argument("--imgsz", type=int, default=320, help="training input side (multiple of 32)")
    parser.add_argument("--export-imgsz", type=int, nargs=2, metavar=("H", "W"),
                        help="input height and width of the exported network (multiples of 32; "
                             "default --imgsz square). A landscape frame letterboxed into a "
                             "rectangle wastes no compute on padding.")
    parser.add_argument("--reexport", action="store_true",
                        help="no training: rebuild the shipped models/detector.onnx (models/warm_start.py) "
                             "and export it again at --export-imgsz, with new reference files and "
                             "manifest entry")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--init", type=Path, metavar="ONNX",
                        help="start from this exported detector's weights (models/warm_start.py) instead of random ones")
    parser.add_argument("--work", default="yolo",
                        help="folder under models/build for this run's data and ultralytics' output")
    parser.add_argument("--lr0", type=float, default=None,
                        help="initial learning rate (ultralytics' own choice when unset)")
    parser.add_argument("--warmup-epochs", type=float, default=3.0, help="ultralytics' learning-rate warm-up")
    parser.add_argument("--close-mosaic", type=int, default=10, help="epochs at the end trained without mosaic")
    parser.add_argument("--smoke", action="store_true", help="tiny data and one epoch; writes under models/build/smoke")
    parser.add_argument("--trial", metavar="NAME",
                        help="a trial run: writes under models/build/NAME and leaves the shipped model and manifest alone")
    parser.add_argument("--records", nargs="*", type=Path, default=[],
                        help="cell trial folders (latentpick-cell's record dir) to add to the training set")
    parser.add_argument("--include-unreviewed", action="store_true",
                        help="with --records, also take frames no person has confirmed (pseudo-labels)")
    parser.add_argument("--reference-only", action="store_true",
                        help="only regenerate models/reference/detector_* from models/detector.onnx")
    args = parser.parse_args()
    export_hw = tuple(args.export_imgsz) if args.export_imgsz else (args.imgsz, args.imgsz)
    if any(v < 32 or v % 32 for v in export_hw):
        raise SystemExit(f"--export-imgsz {export_hw}: both sides must be multiples of 32")
    if args.reference_only:
        reference_only(args.seed, args.held_out)
        return
    if args.smoke:
        args.scenes, args.held_out, args.epochs = 2, 1, 1
        args.randomized_scenes = min(args.randomized_scenes, 1)
        args.clustered_scenes = min(args.clustered_scenes, 1)
        args.stacked_scenes = min(args.stacked_scenes, 1)
    if args.reexport:
        reexport(export_hw, args.imgsz, args.seed, args.held_out, smoke=args.smoke)
        return

    from ultralytics import YOLO
    import torch

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    work = BUILD / ("smoke" if args.smoke else args.work)
    out_dir = BUILD / "smoke" if args.smoke else (BUILD / args.trial if args.trial else MODELS)
    out_dir.mkdir(parents=True, exist_ok=True)
    train_dirs, val_dirs = training_data(work, args.seed, args.scenes, args.randomized_scenes, args.held_out,
                                         args.clustered_scenes, args.stacked_scenes)
    train_dir, val_dir = train_dirs[0], val_dirs[0]
    added = add_records(train_dir, args.records, args.include_unreviewed)
    if args.records:
        print(f"added {added} recorded frames from {len(args.records)} trial folder(s)", file=sys.stderr)
    data_yaml = work / "data.yaml"
    listing = lambda dirs: "[" + ", ".join(str(d / "images") for d in dirs) + "]"  # noqa: E731
    data_yaml.write_text(
        f"path: {work}\ntrain: {listing(train_dirs)}\nval: {listing(val_dirs)}\nnames:\n  0: nut\n"
    )
    n_train = sum(len(list((d / "images").glob("*.png"))) for d in train_dirs)
    n_boxes = sum(len(p.read_text().split("\n")) - 1 for d in train_dirs for p in (d / "labels").glob("*.txt"))
    print(f"training on {n_train} frames with {n_boxes} labelled graspable nuts", file=sys.stderr)

    init_note = {}
    if args.init:
        from warm_start import checkpoint_from_onnx

        frames = sorted((train_dirs[-1] / "images").glob("*.png"))[:32]
        init_sha = sha256(args.init)
        model = YOLO(str(checkpoint_from_onnx(args.init, args.imgsz, frames, work / "init.pt")))
        init_note = {"init": {"from": str(args.init), "sha256": init_sha}}
    else:
        model = YOLO("yolov8n.yaml")
    tuning = {"lr0": args.lr0, "optimizer": "AdamW"} if args.lr0 is not None else {}
    started = time.time()
    model.train(**tuning,
        warmup_epochs=args.warmup_epochs, close_mosaic=args.close_mosaic,
        data=str(data_yaml), epochs=args.epochs, imgsz=args.imgsz, batch=args.batch,
        # pretrained=True keeps the warm start's weights (nothing is downloaded:
        # the model came from a local file or from yolov8n.yaml).
        device="cpu", workers=0, pretrained=bool(args.init), amp=False, plots=False,
        seed=args.seed, deterministic=True, project=str(work), name="run", exist_ok=True,
        cache="ram", verbose=False, patience=0, degrees=args.degrees, scale=args.scale,
    )
    train_seconds = time.time() - started
    held_out = {}
    for d in val_dirs:
        one = work / f"val_{d.name}.yaml"
        one.write_text(f"path: {work}\ntrain: {train_dir / 'images'}\nval: {d / 'images'}\nnames:\n  0: nut\n")
        metrics = model.val(data=str(one), imgsz=args.imgsz, batch=args.batch, device="cpu",
                            plots=False, workers=0, split="val", verbose=False,
                            project=str(work), name=f"val_{d.name}", exist_ok=True)
        map50, map50_95 = float(metrics.box.map50), float(metrics.box.map)
        held_out[d.name] = {"map50": round(map50, 4), "map50_95": round(map50_95, 4)}
        print(f"{d.name}: mAP50 {map50:.3f}, mAP50-95 {map50_95:.3f}", file=sys.stderr)

    target = export_onnx(model, export_hw, out_dir / "detector.onnx")
    reference = write_reference(target, val_dir, export_hw, out_dir / "reference")

    if args.smoke or args.trial:
        print(f"{'smoke' if args.smoke else 'trial'} run done: {target}", file=sys.stderr)
        return
    update_manifest("detector", {
        "path": "detector.onnx",
        "sha256": sha256(target),
        "architecture": "YOLOv8n from yolov8n.yaml, no pretrained weights"
                        + (f", fine-tuned from our earlier detector ({args.init.name})" if args.init else ""),
        **init_note,
        "classes": ["nut"],
        **io_entries(export_hw),
        "command": "models/train_yolo.py " + " ".join(
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items()
            if v is not None and k not in ("smoke", "reference_only", "trial", "records", "include_unreviewed", "work",
                                           "reexport")),
        "data": data_manifest(args.seed, args.scenes, args.randomized_scenes, args.held_out, n_train, n_boxes,
                              args.clustered_scenes, args.stacked_scenes),
        "held_out": held_out,
        "train_seconds": round(train_seconds),
        "reference": reference,
    })


def anchors(hw: tuple[int, int]) -> int:
    """Number of YOLOv8 anchor points at strides 8, 16 and 32 for an input of `hw` (height, width)."""
    return sum((hw[0] // s) * (hw[1] // s) for s in (8, 16, 32))


def io_entries(hw: tuple[int, int]) -> dict:
    """The manifest's `inputs` and `outputs` of a detector exported at `hw` (height, width)."""
    return {
        "inputs": [{"name": "images", "shape": [1, 3, hw[0], hw[1]], "type": "float32",
                    "layout": "RGB, 0..1, letterboxed with gray 114"}],
        "outputs": [{"name": "output0", "shape": [1, 5, anchors(hw)], "type": "float32",
                     "layout": "rows cx, cy, w, h (input pixels), then one score per class"}],
    }


def export_onnx(model, hw: tuple[int, int], target: Path) -> Path:
    """Exports an ultralytics model to ONNX at a fixed input of `hw` (height, width) and copies it to `target`."""
    size = hw[0] if hw[0] == hw[1] else list(hw)
    exported = Path(model.export(format="onnx", imgsz=size, dynamic=False, simplify=False,
                                 opset=17, half=False, device="cpu"))
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(exported, target)
    return target


def reexport(hw: tuple[int, int], imgsz: int, seed: int, held_out: int, smoke: bool = False) -> None:
    """Exports the shipped detector's weights again at `hw` (height, width), without training.

    The network is fully convolutional, so the weights serve any input whose
    sides are multiples of 32; only the letterbox, the anchor count and the
    scale at which parts appear change. The manifest entry keeps its training
    record and gains an `export` record (source digest, size, command). With
    `smoke`, the file and its reference go to models/build/smoke and the
    shipped model and manifest are left alone.
    """
    import json

    from ultralytics import YOLO
    from warm_start import checkpoint_from_onnx

    source = MODELS / "detector.onnx"
    source_sha = sha256(source)
    work = BUILD / ("smoke" if smoke else "reexport")
    val_dir = export(work / "val" if smoke else BUILD / "yolo" / "val", NUT_ONLY_PRESETS, HELD_OUT_SEED + seed, held_out)
    frames = sorted((val_dir / "images").glob("*.png"))[:32]
    model = YOLO(str(checkpoint_from_onnx(source, imgsz, frames, work / "source.pt")))
    staged = export_onnx(model, hw, work / "reexported.onnx")
    if smoke:
        write_reference(staged, val_dir, hw, work / "reference")
        print(f"smoke re-export done: {staged} at {hw[0]}x{hw[1]} (height x width)", file=sys.stderr)
        return
    shutil.copyfile(staged, source)
    reference = write_reference(source, val_dir, hw, MODELS / "reference")
    manifest = json.loads((MODELS / "manifest.json").read_text())
    (entry,) = [m for m in manifest["models"] if m["role"] == "detector"]
    entry.pop("role")
    earlier = entry.get("export", {})
    entry.update(io_entries(hw))
    entry["sha256"] = sha256(source)
    entry["reference"] = reference
    entry["export"] = {
        # The weights as trained: the first re-export's source, kept through later ones.
        "weights_from_sha256": earlier.get("weights_from_sha256", source_sha),
        "imgsz": list(hw),
        "command": f"models/train_yolo.py --reexport --export-imgsz {hw[0]} {hw[1]}",
    }
    update_manifest("detector", entry)
    print(f"re-exported {source} at {hw[0]}x{hw[1]} (height x width)", file=sys.stderr)


def write_reference(onnx_path: Path, val_dir: Path, hw: tuple[int, int], ref_dir: Path) -> dict:
    """Runs ultralytics' own predictor on held-out frames with the exported ONNX file.

    Saves, for the Rust tests: the first frame, ultralytics' letterboxed input
    for it (PNG), the raw network output for that input, and the boxes after
    NMS (frame pixels) of ultralytics' predictor for three frames.
    """
    import json

    import onnxruntime as ort
    from PIL import Image
    from ultralytics import YOLO
    from ultralytics.data.augment import LetterBox

    ref_dir.mkdir(parents=True, exist_ok=True)
    frames = sorted((val_dir / "images").glob("*.png"))
    frames = [frames[0], frames[len(frames) // 2], frames[-1]]
    rgb = np.asarray(Image.open(frames[0]).convert("RGB"))
    boxed = LetterBox(hw, auto=False, center=True)(image=rgb[:, :, ::-1].copy())[:, :, ::-1]
    Image.fromarray(np.ascontiguousarray(boxed)).save(ref_dir / "detector_input.png")
    tensor = boxed.astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    (output,) = session.run(None, {"images": np.ascontiguousarray(tensor)})
    np.save(ref_dir / "detector_output.npy", output.astype(np.float32))

    model = YOLO(str(onnx_path), task="detect")
    conf, iou = 0.25, 0.7
    cases = []
    for k, frame in enumerate(frames):
        name = f"detector_frame_{k}.png"
        shutil.copyfile(frame, ref_dir / name)
        (result,) = model.predict(str(frame), imgsz=list(hw), conf=conf, iou=iou, device="cpu", verbose=False)
        boxes = result.boxes
        cases.append({"frame": f"reference/{name}",
                      "boxes_xyxy": [[round(float(v), 3) for v in b] for b in boxes.xyxy.tolist()],
                      "scores": [round(float(v), 5) for v in boxes.conf.tolist()]})
    (ref_dir / "detector_boxes.json").write_text(json.dumps(
        {"confidence": conf, "iou": iou, "imgsz": list(hw), "cases": cases}, indent=1) + "\n")
    return {"input": "reference/detector_input.png", "output": "reference/detector_output.npy",
            "boxes": "reference/detector_boxes.json"}


def reference_only(seed: int, held_out: int) -> None:
    """Regenerates the reference files of the committed detector (at its own input size) and its manifest entry."""
    import json

    val_dir = export(BUILD / "yolo" / "val", NUT_ONLY_PRESETS, HELD_OUT_SEED + seed, held_out)
    manifest = json.loads((MODELS / "manifest.json").read_text())
    (entry,) = [m for m in manifest["models"] if m["role"] == "detector"]
    hw = tuple(entry["inputs"][0]["shape"][2:])
    reference = write_reference(MODELS / "detector.onnx", val_dir, hw, MODELS / "reference")
    entry.pop("role")
    entry["reference"] = reference
    update_manifest("detector", entry)


if __name__ == "__main__":
    main()
