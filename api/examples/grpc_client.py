"""A Python gRPC client of latentpick, with stubs generated from api/latentpick.proto.

    python3 api/examples/grpc_client.py frame.png [127.0.0.1:50051] [--check]

Needs grpcio and grpcio-tools (pip install -r api/examples/requirements.txt).
The stubs are generated at start into a temporary folder (removed once
they are imported), so the .proto is the one source of the messages. Every operation is called with its typed
request; the template travels as its 4-float latent, as over HTTP.

With --check (CI runs it this way) it also asserts what it gets: each
operation answers, and bad fields (an unknown enum value, a NaN, a threshold
out of range, a latent of 2 values, a truncated PNG) are INVALID_ARGUMENT
with the HTTP API's error code first in the message. It waits up to 120 s
for the server to be ready (UNAVAILABLE means loading; retry).
"""

import importlib
import math
import os
import sys
import tempfile
import time

import grpc
from grpc_tools import protoc

API = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def load_stubs():
    """Compiles latentpick.proto and imports its messages and service stubs."""
    with tempfile.TemporaryDirectory(prefix="latentpick-grpc-") as out:
        args = ["protoc", f"-I{API}", f"--python_out={out}", f"--grpc_python_out={out}",
                os.path.join(API, "latentpick.proto")]
        if protoc.main(args) != 0:
            sys.exit("grpc_tools.protoc could not compile api/latentpick.proto")
        sys.path.insert(0, out)
        try:
            # Imported modules stay loaded once their files are gone.
            return importlib.import_module("latentpick_pb2"), importlib.import_module("latentpick_pb2_grpc")
        finally:
            sys.path.remove(out)


def wait_ready(call, deadline_s=120.0):
    """Calls `call` until the server stops answering UNAVAILABLE (models loading)."""
    started = time.monotonic()
    while True:
        try:
            return call()
        except grpc.RpcError as e:
            if e.code() not in (grpc.StatusCode.UNAVAILABLE,) or time.monotonic() - started > deadline_s:
                raise
            time.sleep(1.0)


def expect_invalid(call, code_prefix, what):
    """Asserts that `call` fails with INVALID_ARGUMENT and a message starting with `code_prefix`."""
    try:
        call()
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, f"{what}: {e.code()} {e.details()}"
        assert e.details().startswith(code_prefix), f"{what}: {e.details()!r}"
        print(f"  {what}: INVALID_ARGUMENT, {e.details()[:90]}")
        return
    raise AssertionError(f"{what}: accepted")


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--check"]
    check = "--check" in sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    with open(args[0], "rb") as f:
        image = f.read()
    address = args[1] if len(args) > 1 else "127.0.0.1:50051"
    pb, rpc = load_stubs()
    channel = grpc.insecure_channel(address, options=[("grpc.max_receive_message_length", 64 << 20)])
    stub = rpc.LatentpickStub(channel)
    # Optional: metadata=[("authorization", "Bearer <token>")] on each call when the server has API keys.

    def frame(**fields):
        return pb.Frame(image=image, media_type="image/png", **fields)

    detect = wait_ready(lambda: stub.Detect(pb.DetectRequest(frame=frame(), confidence=0.25), timeout=60))
    print(f"detect: {len(detect.detections)} boxes on {detect.image.width}x{detect.image.height}")

    update = stub.UpdateTemplate(pb.TemplateRequest(frame=frame(), strategy=pb.UPDATE_STRATEGY_CEM,
                                                    return_template=True), timeout=60)
    latent = list(update.latent)
    print(f"template: latent {[round(v, 3) for v in latent]}, best score {update.best_score:.3f}, "
          f"{len(update.detections)} peaks, {update.search.iterations} CEM steps")

    match = stub.Match(pb.MatchRequest(frame=frame(), latent=latent, threshold=0.6), timeout=60)
    print(f"match: best score {match.best_score:.3f}, {len(match.detections)} peaks")

    refine = stub.Refine(pb.RefineRequest(frame=frame(), strategy=pb.REFINE_STRATEGY_CEM_WARM,
                                          return_templates=True), timeout=120)
    accepted = [d for d in refine.detections if d.accepted]
    print(f"refine: {len(refine.detections)} proposals, {len(accepted)} accepted, "
          f"{refine.timings.total_ms:.0f} ms")

    png = stub.RenderTemplate(pb.RenderTemplateRequest(latent=latent), timeout=30)
    print(f"render: {len(png.png)} PNG bytes")

    if not check:
        return
    assert detect.image.width > 0 and len(detect.detections) > 0, "detect found nothing"
    assert all(len(d.box) == 4 for d in detect.detections)
    assert len(latent) == 4 and all(math.isfinite(v) for v in latent)
    assert update.search.strategy == "cem" and update.template_png.startswith(b"\x89PNG")
    assert abs(match.best_score - update.best_score) < 1e-3, (match.best_score, update.best_score)
    assert accepted, "refine accepted no detection"
    assert all(len(d.latent) == 4 and d.template_png.startswith(b"\x89PNG") for d in accepted)
    assert png.png.startswith(b"\x89PNG")

    print("bad fields:")
    expect_invalid(lambda: stub.Refine(pb.RefineRequest(frame=frame(), strategy=42), timeout=30),
                   "invalid_params", "unknown RefineStrategy 42")
    expect_invalid(lambda: stub.Refine(pb.RefineRequest(frame=frame(), accept_threshold=float("nan")), timeout=30),
                   "invalid_params", "accept_threshold NaN")
    expect_invalid(lambda: stub.Detect(pb.DetectRequest(frame=frame(), confidence=1.5), timeout=30),
                   "invalid_params", "confidence 1.5")
    expect_invalid(lambda: stub.Match(pb.MatchRequest(frame=frame(), latent=[0.5, 1.0]), timeout=30),
                   "invalid_params", "latent of 2 values")
    expect_invalid(lambda: stub.UpdateTemplate(pb.TemplateRequest(frame=frame(),
                                                                  strategy=pb.UPDATE_STRATEGY_CEM_WARM), timeout=30),
                   "invalid_params", "CEM_WARM without a latent")
    expect_invalid(lambda: stub.Detect(pb.DetectRequest(frame=pb.Frame(image=image[: len(image) // 2],
                                                                       media_type="image/png")), timeout=30),
                   "invalid_image", "PNG cut in half")
    expect_invalid(lambda: stub.RenderTemplate(pb.RenderTemplateRequest(latent=[0.0, 0.0, 0.0]), timeout=30),
                   "invalid_params", "render a latent of 3 values")
    print("grpc check: every operation answered; bad fields are INVALID_ARGUMENT")


if __name__ == "__main__":
    main()
