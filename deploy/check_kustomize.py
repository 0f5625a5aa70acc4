"""Checks that each kustomization.yaml names only files and folders that exist.

    python deploy/check_kustomize.py deploy/k8s/kustomization.yaml deploy/k8s/gpu/kustomization.yaml

(No kustomize binary comes from the package registries; the manifests
themselves are validated by kubernetes-validate.)
"""

import pathlib
import sys

import yaml

for path in map(pathlib.Path, sys.argv[1:]):
    spec = yaml.safe_load(path.read_text())
    if spec.get("kind") != "Kustomization":
        sys.exit(f"{path}: kind {spec.get('kind')!r}, expected Kustomization")
    refs = list(spec.get("resources", [])) + [p["path"] for p in spec.get("patches", [])]
    for ref in refs:
        target = path.parent / ref
        if target.is_dir():
            if not (target / "kustomization.yaml").is_file():
                sys.exit(f"{path}: {ref} is a folder without a kustomization.yaml")
        elif not target.is_file():
            sys.exit(f"{path}: {ref} does not exist")
    print(f"{path}: {len(refs)} references, all present")
