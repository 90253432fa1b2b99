"""Where things live: the repository's data tables, the user's data directory and cache, run directories."""

from __future__ import annotations

import os
from pathlib import Path

#: Repository root (the folder holding ``flatfoot/``, ``data/`` and ``notebooks/``).
ROOT = Path(__file__).resolve().parents[2]
#: The project's own tables (materials, anatomy, datasets' checksums, patient.toml files).
DATA = ROOT / "data"
#: Parameter profiles (``paper.yaml``, ``ci.yaml``).
PARAMS = ROOT / "params"
#: Default root of run outputs; override with ``FLATFOOT_BUILD``.
BUILD = Path(os.environ.get("FLATFOOT_BUILD", ROOT / "build"))

#: Environment variable naming a folder that holds datasets (e.g. ``../shared/data``).
DATA_DIR_ENV = "FLATFOOT_DATA"


def data_dir() -> Path | None:
    """The data directory named by ``FLATFOOT_DATA``, or None when it is unset or empty."""
    value = os.environ.get(DATA_DIR_ENV, "").strip()
    return Path(value).expanduser().resolve() if value else None


def cache_dir() -> Path:
    """The per-user cache for downloaded datasets (``$XDG_CACHE_HOME/flatfoot`` or ``~/.cache/flatfoot``)."""
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "flatfoot"


def run_dir(patient_id: str, notebook: str, build: Path | None = None) -> Path:
    """``build/runs/<patient-id>/<notebook>/``, created if missing."""
    path = Path(build or BUILD) / "runs" / patient_id / notebook
    path.mkdir(parents=True, exist_ok=True)
    return path
