"""Dataset look-up and the checksum-verified download, against a local HTTP server on loopback."""

from __future__ import annotations

import functools
import http.server
import shutil
import threading
from pathlib import Path

import pytest

from flatfoot.io import atomic, datasets, paths

NAME = "bodyparts3d_right_foot"


def serve_as_upstream(src: Path, root: Path, corrupt: str | None = None) -> Path:
    """Lay out ``src``'s files as the upstream repositories do: ``<repo>/<commit>/<path>``."""
    for f in datasets.manifest(NAME):
        target = root / f.source_repo / f.source_commit / f.source_path
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / f.file, target)
        if f.file == corrupt:
            data = bytearray(target.read_bytes())
            data[100] ^= 0xFF  # one flipped byte, same size
            target.write_bytes(bytes(data))
    return root


@pytest.fixture
def server(tmp_path):
    """Start a loopback HTTP server over a folder; yields (folder, base URL)."""
    root = tmp_path / "upstream"
    root.mkdir()
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    handler.log_message = lambda *a, **k: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield root, f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


def test_manifest_lists_every_file_with_a_checksum():
    files = datasets.manifest(NAME)
    assert len(files) == 31  # 28 bones, 2 skins, the licence
    assert all(len(f.sha256) == 64 and f.bytes > 0 for f in files)
    assert {f.file for f in files} >= {"bones/talus.stl", "skin/skin_right_leg_remesh25k.stl"}


def test_download_verifies_and_lands_complete(server, default_dataset, tmp_path):
    root, url = server
    serve_as_upstream(default_dataset, root)
    dest = tmp_path / "cache" / NAME
    datasets.fetch(NAME, dest, base_url=url, progress=False)
    assert datasets.verify(dest, NAME) == []


def test_corrupted_download_is_rejected_and_not_kept(server, default_dataset, tmp_path):
    root, url = server
    serve_as_upstream(default_dataset, root, corrupt="bones/navicular.stl")
    dest = tmp_path / "cache" / NAME
    with pytest.raises(datasets.DatasetError, match=r"navicular\.stl failed its checksum"):
        datasets.fetch(NAME, dest, base_url=url, progress=False)
    assert not (dest / "bones" / "navicular.stl").exists()
    assert not [p for p in dest.rglob("*") if p.name.startswith(".")], "no temporary file may be left behind"


def test_missing_upstream_file_names_it(server, default_dataset, tmp_path):
    root, url = server
    serve_as_upstream(default_dataset, root)
    f = next(f for f in datasets.manifest(NAME) if f.file == "bones/cuboid.stl")
    (root / f.source_repo / f.source_commit / f.source_path).unlink()
    with pytest.raises(datasets.DatasetError, match=r"cuboid\.stl failed"):
        datasets.fetch(NAME, tmp_path / "dest", base_url=url, progress=False)


def test_lookup_order_data_dir_then_cache_then_download(server, default_dataset, tmp_path, monkeypatch):
    root, url = server
    serve_as_upstream(default_dataset, root)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv(datasets.BASE_URL_ENV, url)
    # 1. the data directory wins
    monkeypatch.setenv(paths.DATA_DIR_ENV, str(default_dataset.parent))
    assert datasets.dataset_dir(NAME) == default_dataset
    # 2. without it: nothing cached yet, so with download=False it is an error naming where it looked
    monkeypatch.delenv(paths.DATA_DIR_ENV)
    with pytest.raises(datasets.DatasetError, match="not found"):
        datasets.dataset_dir(NAME, download=False)
    # 3. ... and with the download it lands, verified, in the cache
    got = datasets.dataset_dir(NAME)
    assert got == tmp_path / "xdg" / "flatfoot" / NAME and datasets.verify(got, NAME) == []
    # an altered data directory is refused, not silently used
    bad = tmp_path / "bad"
    shutil.copytree(default_dataset, bad / NAME)
    (bad / NAME / "bones" / "talus.stl").write_bytes(b"not a talus")
    monkeypatch.setenv(paths.DATA_DIR_ENV, str(bad))
    with pytest.raises(datasets.DatasetError, match=r"talus\.stl: checksum mismatch"):
        datasets.dataset_dir(NAME)


def test_files_written_atomically_get_the_permissions_open_would_give_them(tmp_path):
    """mkstemp's 0600 left 870 of 917 files of a build unreadable to others (issue 38); the renamed file now has
    0666 less the umask, as a plain open() gives."""
    path = atomic.write_text(tmp_path / "a" / "summary.json", "{}\n")
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert path.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777 == 0o666 & ~atomic._UMASK
    assert not list((tmp_path / "a").glob(".*.part*"))  # no temporary sibling left
