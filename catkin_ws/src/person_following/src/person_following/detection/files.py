"""Model files: where installed packages keep them, where derived ones go, sha256 checks.

Nothing here downloads: every network comes from a pinned registry package the
set-up installs (found without importing it), checked by sha256, and anything
derived from it (ONNX export, int8 model, text graph) is cached under the venv.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

from .base import DetectorError

SETUP_HINT = "run `make setup` (scripts/setup.sh) to install the models"
CACHE_ENV = "PERSON_FOLLOWING_MODEL_CACHE"


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def package_dir(package: str, what: str) -> Path:
    """Folder of an installed package, found without importing it (its imports may not exist)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise DetectorError(f"{what} not installed ({package}); {SETUP_HINT}")
    return Path(next(iter(spec.submodule_search_locations)))


def checked(path: Path, sha256: str, verify: bool = True) -> Path:
    """``path``, after checking it exists and (when ``verify``) has the expected sha256."""
    if not path.is_file():
        raise DetectorError(f"model file missing: {path}; {SETUP_HINT}")
    if verify and sha256_file(path) != sha256:
        raise DetectorError(f"model file corrupt (sha256 mismatch): {path}; {SETUP_HINT}")
    return path


def cache_dir() -> Path:
    """Where derived models live: $PERSON_FOLLOWING_MODEL_CACHE or <venv>/share/person_following.

    The venv is the project's (set up by scripts/setup.sh, gitignored), so a derived
    model sits next to the package it is derived from and never in git.
    """
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override)
    return Path(sys.prefix) / "share" / "person_following" / "models"


def write_atomic(path: Path, data: bytes) -> None:
    """A crash mid-write must not leave a truncated cache entry."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)
