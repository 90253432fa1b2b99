"""Known datasets: find them in the data directory or the user cache, or download and verify them.

A dataset is described by ``data/datasets/<name>.csv``: one row per file with its SHA-256, size and
the public repository, commit and path it was copied from. Nothing of the data itself is stored in
the project. Look-up order (:func:`dataset_dir`):

1. ``$FLATFOOT_DATA/<name>/`` (CI and developers point it at ``../shared/data``);
2. the user cache, ``~/.cache/flatfoot/<name>/``;
3. a download of every file from ``$FLATFOOT_DATA_URL`` (default: the raw-file server of the public
   repositories), each file checked against its SHA-256 before it is moved into the cache.
"""

from __future__ import annotations

import csv
import hashlib
import os
import sys
import tomllib
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from flatfoot.io import atomic, paths

#: Base URL of the raw-file server; a file is fetched from ``<base>/<repo>/<commit>/<path>``.
DEFAULT_BASE_URL = "https://raw.githubusercontent.com"
BASE_URL_ENV = "FLATFOOT_DATA_URL"


class DatasetError(RuntimeError):
    """A dataset is missing, incomplete or fails its checksums; the message says which file and what to do."""


@dataclass(frozen=True)
class DataFile:
    file: str  #: path inside the dataset folder
    sha256: str
    bytes: int
    source_repo: str
    source_commit: str
    source_path: str

    def url(self, base: str) -> str:
        return f"{base.rstrip('/')}/{self.source_repo}/{self.source_commit}/{self.source_path}"


def manifest(name: str) -> list[DataFile]:
    """The files of dataset ``name`` as listed in ``data/datasets/<name>.csv``."""
    path = paths.DATA / "datasets" / f"{name}.csv"
    if not path.is_file():
        known = sorted(p.stem for p in (paths.DATA / "datasets").glob("*.csv"))
        raise DatasetError(f"{path}: no such dataset '{name}'; known datasets: {', '.join(known)}")
    with open(path, newline="") as fh:
        return [DataFile(r["file"], r["sha256"], int(r["bytes"]), r["source_repo"], r["source_commit"],
                         r["source_path"]) for r in csv.DictReader(fh)]


def metadata(name: str) -> dict:
    """Title, licence, credit line and citation of dataset ``name`` (``data/datasets/<name>.toml``)."""
    path = paths.DATA / "datasets" / f"{name}.toml"
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def verify(folder: Path, name: str) -> list[str]:
    """Problems with the copy of dataset ``name`` in ``folder``, one line each (empty when it is complete)."""
    problems = []
    for f in manifest(name):
        path = folder / f.file
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif path.stat().st_size != f.bytes or sha256(path) != f.sha256:
            problems.append(f"{path}: checksum mismatch (expected SHA-256 {f.sha256[:12]}…)")
    return problems


def fetch(name: str, dest: Path, base_url: str | None = None, progress: bool = True) -> Path:
    """Download every file of dataset ``name`` into ``dest``, verifying each SHA-256 before it lands.

    A file that already has the right checksum is not downloaded again. A file whose download fails
    its checksum is discarded and a :class:`DatasetError` names it; nothing half-written is left.
    """
    base = base_url or os.environ.get(BASE_URL_ENV, "").strip() or DEFAULT_BASE_URL
    files = manifest(name)
    for k, f in enumerate(files, 1):
        target = dest / f.file
        if target.is_file() and sha256(target) == f.sha256:
            continue
        url = f.url(base)
        if progress:
            print(f"[{k}/{len(files)}] {f.file} ← {url}", file=sys.stderr, flush=True)
        try:
            with urllib.request.urlopen(url, timeout=60) as response:
                data = response.read()
        except (urllib.error.URLError, OSError) as err:
            raise DatasetError(f"{url}: download of {name}/{f.file} failed ({err}); set {paths.DATA_DIR_ENV} "
                               f"to a folder holding '{name}/' instead") from None
        got = hashlib.sha256(data).hexdigest()
        if got != f.sha256 or len(data) != f.bytes:
            raise DatasetError(f"{url}: {name}/{f.file} failed its checksum (SHA-256 {got[:12]}…, expected "
                               f"{f.sha256[:12]}…, {len(data)} of {f.bytes} bytes); the file was discarded")
        atomic.write_bytes(target, data)
    return dest


def dataset_dir(name: str, download: bool = True) -> Path:
    """The folder holding a complete, verified copy of dataset ``name`` (see the module docstring)."""
    candidates = []
    if (root := paths.data_dir()) is not None:
        candidates.append(root / name)
    candidates.append(paths.cache_dir() / name)
    for folder in candidates:
        if folder.is_dir():
            problems = verify(folder, name)
            if not problems:
                return folder
            if folder != candidates[-1] or not download:
                raise DatasetError(f"{folder}: dataset '{name}' is incomplete or altered: {problems[0]}"
                                   + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    if not download:
        raise DatasetError(f"dataset '{name}' not found in {' or '.join(map(str, candidates))}; set "
                           f"{paths.DATA_DIR_ENV} or allow the download")
    dest = candidates[-1]
    fetch(name, dest)
    if problems := verify(dest, name):
        raise DatasetError(f"{dest}: {problems[0]}")
    return dest

