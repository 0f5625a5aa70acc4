"""Checks what the compose schema cannot: deploy/compose.yaml's references.

    python deploy/check_compose.py deploy/compose.yaml

Every config, secret and named volume a service uses is declared at the top
level, and every file it names exists; every cell (a service with a
`cell.toml` config) has its own secret, whose token is listed once in the
server's API key file, and its configuration reads the key from where the
secret is mounted and talks to the `server` service.
"""

import pathlib
import sys
import tomllib

import yaml


def fail(message: str) -> None:
    sys.exit(f"{compose_path}: {message}")


compose_path = pathlib.Path(sys.argv[1])
base = compose_path.parent
spec = yaml.safe_load(compose_path.read_text())
services = spec["services"]
for kind in ("configs", "secrets"):
    for name, entry in (spec.get(kind) or {}).items():
        if not (base / entry["file"]).is_file():
            fail(f"{kind} {name}: no file {entry['file']}")
for name, service in services.items():
    for kind in ("configs", "secrets"):
        for ref in service.get(kind, []):
            ref_name = ref if isinstance(ref, str) else ref["source"]
            if ref_name not in (spec.get(kind) or {}):
                fail(f"service {name} uses {kind[:-1]} {ref_name!r}, which is not declared")
    for volume in service.get("volumes", []):
        source = volume.split(":")[0]
        if not source.startswith((".", "/")) and source not in (spec.get("volumes") or {}):
            fail(f"service {name} mounts volume {source!r}, which is not declared")

server = services["server"]
keys_file = server["environment"]["LATENTPICK_API_KEYS_FILE"]
keys_secret = keys_file.removeprefix("/run/secrets/")
key_lines = (base / spec["secrets"][keys_secret]["file"]).read_text().splitlines()
tokens = {}
for line in key_lines:
    line = line.strip()
    if line and not line.startswith("#"):
        cell, token = line.split(":", 1)
        tokens[token.strip()] = cell.strip()

cells = 0
seen_tokens = set()
for name, service in services.items():
    configs = [c for c in service.get("configs", []) if isinstance(c, dict) and c["target"].endswith("cell.toml")]
    if not configs:
        continue
    cells += 1
    config = tomllib.loads((base / spec["configs"][configs[0]["source"]]["file"]).read_text())
    if not config["server"]["url"].startswith("http://server:"):
        fail(f"{name}: server.url {config['server']['url']!r} is not the server service")
    key_path = config["server"]["api_key_file"]
    secret = key_path.removeprefix("/run/secrets/")
    if secret not in service.get("secrets", []):
        fail(f"{name}: reads its key from {key_path}, but secret {secret!r} is not mounted")
    token = (base / spec["secrets"][secret]["file"]).read_text().splitlines()[0].strip()
    if token not in tokens:
        fail(f"{name}: its token is not in the server's key file")
    if token in seen_tokens:
        fail(f"{name}: shares its token with another cell")
    seen_tokens.add(token)
    print(f"{name}: key of {tokens[token]!r}, config {configs[0]['source']}, records in {service['volumes'][0]}")
if cells < 3:
    fail(f"{cells} cells; expected at least 3")
print(f"compose references check: {cells} cells, each with its own key, one server")
