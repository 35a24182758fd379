"""The data layer: parser errors name file and line; download, checksum and cache behaviour."""

from __future__ import annotations

import hashlib
import http.server
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from crowdenv.data import SPLITS, DataFormatError, DataNotFoundError, locate, read_trajectories


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scene.txt"
    p.write_text(text)
    return p


GOOD = "0\t1\t1.0\t2.0\n0\t2\t3.0\t4.0\n10\t1\t1.5\t2.5\n10\t2\t3.5\t4.5\n"


def test_parses_tab_and_space_separated(tmp_path: Path) -> None:
    rec = read_trajectories(_write(tmp_path, GOOD.replace("\t", "  ")))
    assert rec.steps.tolist() == [0, 0, 1, 1] and rec.ped_ids.tolist() == [1, 2, 1, 2]
    np.testing.assert_array_equal(rec.xy[2], [1.5, 2.5])
    assert rec.duration == pytest.approx(0.4)


@pytest.mark.parametrize(
    "text, line, message",
    [
        ("0\t1\t1.0\n", 1, "expected 4 columns"),
        (GOOD + "20\t1\tabc\t2.0\n", 5, "x 'abc' is not a number"),
        (GOOD + "20\t1\t1.0\tnan\n", 5, "not a finite number"),
        (GOOD + "20\t1\tinf\t1.0\n", 5, "not a finite number"),
        (GOOD + "25\t1\t1.0\t1.0\n", 5, "not a multiple of 10"),
        (GOOD + "10\t2\t1.0\t1.0\n", 5, "duplicate row for frame 10, pedestrian 2 .first at line 4."),
        (GOOD + "40\t1\t1.0\t1.0\n", 5, "jumps from frame 10 to frame 40"),
        ("x\t1\t1.0\t1.0\n", 1, "frame id 'x' is not a number"),
        ("0\t1.5\t1.0\t1.0\n", 1, "pedestrian id '1.5' is not an integer"),
        (GOOD + "20\t1\t1e300\t1.0\n", 5, "x = 1e300 m is beyond"),
        (GOOD + "20\t1\t1.0\t-20000\n", 5, "y = -20000 m is beyond"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path: Path, text: str, line: int, message: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(DataFormatError, match=message) as info:
        read_trajectories(path)
    assert info.value.line == line and str(path) in str(info.value)
    assert f"{path}:{line}:" in str(info.value)


def test_binary_file_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "binary.txt"
    path.write_bytes(GOOD.encode() + b"\x89PNG\r\n\x1a\n\x00\xff\xfe\n")
    with pytest.raises(DataFormatError, match="not UTF-8 text") as info:
        read_trajectories(path)
    assert info.value.line == 5 and f"{path}:5:" in str(info.value)


def test_empty_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match="no data rows"):
        read_trajectories(_write(tmp_path, "\n\n"))
    with pytest.raises(FileNotFoundError, match="no such data file"):
        read_trajectories(tmp_path / "absent.txt")


def test_registry_covers_the_public_files() -> None:
    reg = locate.registry()
    assert "eth_ucy/raw/biwi_eth.txt" in reg and "social_implicit_official/eth.pth" in reg
    assert all(len(d) == 64 for d in reg.values())
    assert locate.upstream_path("eth_ucy/raw/biwi_eth.txt") == "datasets/raw/all_data/biwi_eth.txt"
    assert locate.upstream_path("eth_ucy/eth/test/biwi_eth.txt") == "datasets/eth/test/biwi_eth.txt"
    assert (
        locate.upstream_path("social_implicit_official/zara1.pth")
        == "checkpoint/social-implicit-zara1/val_best.pth"
    )
    assert all(f"social_stgcnn_official/{s}.pth" in reg for s in SPLITS)
    assert not any(rel.endswith(".pkl") for rel in reg)  # pickles are never read
    assert (
        locate.upstream_path("social_stgcnn_official/univ.pth")
        == "checkpoint/social-stgcnn-univ/val_best.pth"
    )


def test_each_repository_has_its_base_url(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(locate.DATA_URL_ENV, raising=False)
    assert locate.upstream_base_url("social_stgcnn_official/eth.pth").endswith(
        "/abduallahmohamed/Social-STGCNN/master/")
    assert locate.upstream_base_url("social_implicit_official/eth.pth") == locate.UPSTREAM_BASE_URL
    assert locate.upstream_base_url("eth_ucy/raw/biwi_eth.txt") == locate.UPSTREAM_BASE_URL
    monkeypatch.setenv(locate.DATA_URL_ENV, "http://127.0.0.1:1/mirror/")
    for rel in ("social_stgcnn_official/eth.pth", "eth_ucy/raw/biwi_eth.txt"):
        assert locate.upstream_base_url(rel) == "http://127.0.0.1:1/mirror/"


# --- download, against a local HTTP server on 127.0.0.1 only ------------------------------------
PAYLOAD = GOOD.encode()
REL = "eth_ucy/raw/tiny.txt"


@pytest.fixture()
def server(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    root = tmp_path / "upstream"
    (root / "datasets/raw/all_data").mkdir(parents=True)

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, directory=str(root), **kwargs)

        def log_message(self, *args) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/", root
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture()
def isolated(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    cache = tmp_path / "cache"
    monkeypatch.delenv(locate.DATA_DIR_ENV, raising=False)
    monkeypatch.setenv(locate.CACHE_DIR_ENV, str(cache))
    digest = hashlib.sha256(PAYLOAD).hexdigest()
    monkeypatch.setattr(locate, "registry", lambda: {REL: digest})
    return cache


def test_download_verifies_and_caches(server, isolated: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    url, root = server
    (root / "datasets/raw/all_data/tiny.txt").write_bytes(PAYLOAD)
    monkeypatch.setenv(locate.DATA_URL_ENV, url)
    path = locate.data_path(REL, progress=False)
    assert path == isolated / REL and path.read_bytes() == PAYLOAD
    # the cached copy is used without the network
    monkeypatch.setenv(locate.DATA_URL_ENV, "http://127.0.0.1:9/")
    assert locate.data_path(REL, progress=False) == path


def test_corrupted_download_is_rejected_and_not_cached(
    server, isolated: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    url, root = server
    (root / "datasets/raw/all_data/tiny.txt").write_bytes(PAYLOAD + b"tampered")
    monkeypatch.setenv(locate.DATA_URL_ENV, url)
    with pytest.raises(DataNotFoundError, match="SHA-256"):
        locate.data_path(REL, progress=False)
    leftovers = [p for p in isolated.rglob("*") if p.is_file()] if isolated.exists() else []
    assert leftovers == []


def test_offline_error_says_how_to_get_the_files(isolated: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(locate.DATA_URL_ENV, "http://127.0.0.1:9/")  # nothing listens there
    with pytest.raises(DataNotFoundError, match="CROWDNAV_DATA_DIR") as info:
        locate.data_path(REL, progress=False)
    assert "could not download" in str(info.value)
    with pytest.raises(DataNotFoundError, match="not available locally"):
        locate.data_path(REL, download=False)


def test_data_dir_env_var_wins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "eth_ucy/raw").mkdir(parents=True)
    (tmp_path / REL).write_bytes(PAYLOAD)
    monkeypatch.setattr(locate, "registry", lambda: {REL: "0" * 64})
    monkeypatch.setenv(locate.DATA_DIR_ENV, str(tmp_path))
    assert locate.data_path(REL) == tmp_path / REL
    with pytest.raises(KeyError, match="unknown data file"):
        locate.data_path("eth_ucy/raw/nope.txt")
    monkeypatch.setattr(locate, "registry", lambda: {REL: "0" * 64, "eth_ucy/raw/gone.txt": "0" * 64})
    with pytest.raises(DataNotFoundError, match="does not exist"):
        locate.data_path("eth_ucy/raw/gone.txt")


def test_real_files_match_the_manifest(real_data: None) -> None:
    for rel in ("eth_ucy/raw/biwi_eth.txt", "social_implicit_official/eth.pth",
                "social_stgcnn_official/eth.pth"):
        assert locate.sha256_of(locate.data_path(rel, download=False)) == locate.registry()[rel]
