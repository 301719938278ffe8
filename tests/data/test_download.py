"""download_cmu against a real http.server on 127.0.0.1 (no mocks)."""

import hashlib
import http.server
import json
import re
import socket
import threading
import tomllib
from email.utils import formatdate
from pathlib import Path

import pytest

import rgp_zoo
from rgp_zoo.data.errors import DatasetNotFoundError
from rgp_zoo.data.mocap import (
    ChecksumError,
    DownloadError,
    Skeleton,
    format_amc,
    format_asf,
)
from rgp_zoo.data.mocap.cmu_sha256 import CMU_LINES_SHA256
from rgp_zoo.data.mocap.download import KNOWN_SHA256, _lines_sha256, download_cmu
from rgp_zoo.data.registry import load_dataset


class _Handler(http.server.BaseHTTPRequestHandler):
    """Serves files from ``server.root``: Range, If-Range, ETag, misbehaviours.

    Server switches: ``ranges`` (honour Range), ``if_range`` (honour If-Range),
    ``validators`` (send ETag and Last-Modified), ``drops`` (how many replies to cut
    in half, then close) and ``drop_only`` (cut only this file), ``no_length`` (no
    Content-Length: the body ends when the connection closes), ``chunked``
    (Transfer-Encoding: chunked), ``range_start`` (claim a 206 starts here).
    """

    def log_message(self, *args):  # quiet
        pass

    def do_GET(self):  # noqa: N802
        srv = self.server
        srv.requests.append(
            (self.path, self.headers.get("Range"), self.headers.get("If-Range"))
        )
        path = srv.root / self.path.lstrip("/")
        if not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        etag = '"' + hashlib.sha256(data).hexdigest()[:16] + '"'
        start = 0
        rng = self.headers.get("Range")
        if_range = self.headers.get("If-Range")
        stale = srv.if_range and if_range is not None and if_range != etag
        partial = rng and srv.ranges and not stale
        if srv.chunked:
            self.protocol_version = "HTTP/1.1"
        if partial:
            start = int(rng.split("=")[1].split("-")[0])
            if srv.range_start is not None:  # not where it was asked to start
                start = srv.range_start
            self.send_response(206)
            self.send_header(
                "Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}"
            )
        else:
            self.send_response(200)
        if srv.validators:
            self.send_header("ETag", etag)
            self.send_header(
                "Last-Modified", formatdate(path.stat().st_mtime, usegmt=True)
            )
        body = data[start:]
        if srv.chunked:
            self.send_header("Transfer-Encoding", "chunked")
            self.send_header("Connection", "close")
        elif not srv.no_length:
            self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.close_connection = True
        cut = srv.drops > 0 and srv.drop_only in (None, path.name)
        if cut:
            srv.drops -= 1
            body = body[: len(body) // 2]
        if srv.chunked:
            step = max(len(body) // 4, 1)
            for i in range(0, len(body), step):
                piece = body[i : i + step]
                self.wfile.write(f"{len(piece):x}\r\n".encode() + piece + b"\r\n")
            if not cut:
                self.wfile.write(b"0\r\n\r\n")
        else:
            self.wfile.write(body)
        self.wfile.flush()
        if cut:
            self.connection.shutdown(socket.SHUT_RDWR)


def _serve(root: Path):
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.root, srv.requests = root, []
    srv.drops, srv.drop_only, srv.range_start = 0, None, None
    srv.ranges, srv.if_range, srv.validators = True, True, True
    srv.no_length, srv.chunked = False, False
    thread = threading.Thread(
        target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
    )
    thread.start()
    return srv, f"http://127.0.0.1:{srv.server_address[1]}"


@pytest.fixture
def served(tmp_path, tiny_skeleton, tiny_motion_factory):
    root = tmp_path / "site"
    (root / "07").mkdir(parents=True)
    skel = tiny_skeleton
    (root / "07" / "07.asf").write_text(format_asf(skel), newline="\r\n")
    for t in (1, 2):
        (root / "07" / f"07_{t:02d}.amc").write_text(
            format_amc(tiny_motion_factory(skel, n_frames=400, seed=t)), newline="\r\n"
        )
    srv, url = _serve(root)
    yield srv, url, root
    srv.shutdown()
    srv.server_close()


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _folder(dest: Path, subject: int = 7) -> Path:
    return dest / "cmu" / f"subject{subject:02d}"


@pytest.mark.timeout(30)
def test_download_and_verify(served, tmp_path):
    srv, url, root = served
    sums = {"07_01.amc": _sha(root / "07" / "07_01.amc")}
    paths = download_cmu(7, [1, 2], tmp_path / "data", base_url=url, checksums=sums)
    assert [p.name for p in paths] == ["07.asf", "07_01.amc", "07_02.amc"]
    assert paths[0].parent == tmp_path / "data" / "cmu" / "subject07"
    for p in paths:
        assert p.read_bytes() == (root / "07" / p.name).read_bytes()
    assert not list(paths[0].parent.glob(".*"))  # no .part, no .part.json left
    n = len(srv.requests)
    download_cmu(7, [1, 2], tmp_path / "data", base_url=url)  # there and valid
    assert len(srv.requests) == n


# -- resuming ----------------------------------------------------------------------
@pytest.mark.timeout(30)
def test_dropped_connection_resumes_with_range(served, tmp_path):
    srv, url, root = served
    srv.drops = 1
    download_cmu(7, [1], tmp_path, base_url=url, checksums={}, retries=2)
    got = _folder(tmp_path) / "07.asf"
    assert got.read_bytes() == (root / "07" / "07.asf").read_bytes()
    asf = [(r, i) for p, r, i in srv.requests if p.endswith("07.asf")]
    assert asf[0] == (None, None)
    rng, if_range = asf[1]
    assert rng.startswith("bytes=") and rng != "bytes=0-"
    assert if_range and if_range.startswith('"')  # the ETag of the first reply


@pytest.mark.timeout(30)
def test_chunked_reply_cut_short_is_resumed(served, tmp_path):
    srv, url, root = served
    srv.chunked, srv.drops, srv.drop_only = True, 1, "07_01.amc"
    download_cmu(7, [1], tmp_path, base_url=url, checksums={}, retries=1)
    got = _folder(tmp_path) / "07_01.amc"
    assert got.read_bytes() == (root / "07" / "07_01.amc").read_bytes()
    amc = [r for p, r, _ in srv.requests if p.endswith("07_01.amc")]
    assert amc[0] is None and amc[1].startswith("bytes=")


@pytest.mark.timeout(30)
def test_partial_kept_then_resumed_on_next_call(served, tmp_path):
    srv, url, root = served
    srv.drops = 10
    with pytest.raises(
        DownloadError, match=r"download failed after 2 attempt\(s\).*resumed"
    ):
        download_cmu(7, [], tmp_path, base_url=url, checksums={}, retries=1)
    folder = _folder(tmp_path)
    part = folder / ".07.asf.part"
    assert part.exists() and not (folder / "07.asf").exists()
    assert json.loads((folder / ".07.asf.part.json").read_text())["etag"]
    srv.drops = 0
    download_cmu(7, [], tmp_path, base_url=url, checksums={})
    assert (folder / "07.asf").read_bytes() == (root / "07" / "07.asf").read_bytes()
    assert not part.exists()
    assert srv.requests[-1][1] is not None  # that last call resumed


@pytest.mark.timeout(30)
def test_server_ignoring_range_restarts(served, tmp_path):
    srv, url, root = served
    srv.drops, srv.ranges = 1, False
    download_cmu(7, [2], tmp_path, base_url=url, checksums={}, retries=1)
    got = _folder(tmp_path) / "07_02.amc"
    assert got.read_bytes() == (root / "07" / "07_02.amc").read_bytes()


def _stale_part(folder: Path, url: str, old: bytes, record: bool) -> None:
    """A .part of an older version of 07.asf, as a dropped download leaves it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / ".07.asf.part").write_bytes(old[: len(old) // 2])
    if record:
        (folder / ".07.asf.part.json").write_text(
            json.dumps(
                {
                    "url": f"{url}/07/07.asf",
                    "etag": '"an-older-version"',
                    "last_modified": None,
                    "total": len(old),
                }
            )
        )


def _older_asf(skel: Skeleton) -> bytes:
    """07.asf as it was before the server's copy changed (other bone lengths)."""
    old = format_asf(skel).replace("length 4.0", "length 4.5")
    return old.replace("\n", "\r\n").encode()


@pytest.mark.timeout(30)
@pytest.mark.parametrize("if_range", [True, False], ids=["if-range", "range-only"])
def test_stale_part_of_another_version_is_discarded(
    served, tmp_path, tiny_skeleton, if_range
):
    srv, url, root = served
    srv.if_range = if_range
    _stale_part(_folder(tmp_path), url, _older_asf(tiny_skeleton), record=True)
    download_cmu(7, [], tmp_path, base_url=url, checksums={})
    got = _folder(tmp_path) / "07.asf"
    assert got.read_bytes() == (root / "07" / "07.asf").read_bytes()
    assert srv.requests[0][2] == '"an-older-version"'  # sent If-Range
    if not if_range:  # a 206 with another ETag: asked again from zero
        assert [r for _, r, _ in srv.requests] == [srv.requests[0][1], None]


@pytest.mark.timeout(30)
def test_stale_part_without_record_is_not_resumed(served, tmp_path, tiny_skeleton):
    srv, url, root = served
    _stale_part(_folder(tmp_path), url, _older_asf(tiny_skeleton), record=False)
    download_cmu(7, [], tmp_path, base_url=url, checksums={})
    got = _folder(tmp_path) / "07.asf"
    assert got.read_bytes() == (root / "07" / "07.asf").read_bytes()
    assert [r for _, r, _ in srv.requests] == [None]


@pytest.mark.timeout(30)
def test_no_validators_means_no_resume(served, tmp_path):
    srv, url, root = served
    srv.validators, srv.drops = False, 1
    download_cmu(7, [], tmp_path, base_url=url, checksums={}, retries=1)
    got = _folder(tmp_path) / "07.asf"
    assert got.read_bytes() == (root / "07" / "07.asf").read_bytes()
    assert [r for _, r, _ in srv.requests] == [None, None]


@pytest.mark.timeout(30)
def test_206_starting_elsewhere_is_not_appended(served, tmp_path):
    srv, url, root = served
    srv.drops, srv.range_start = 1, 0  # answers a resume with bytes 0-…
    download_cmu(7, [], tmp_path, base_url=url, checksums={}, retries=1)
    got = _folder(tmp_path) / "07.asf"
    assert got.read_bytes() == (root / "07" / "07.asf").read_bytes()


# -- what arrived is checked -------------------------------------------------------
@pytest.mark.timeout(30)
def test_reply_without_length_cut_short_is_not_put_in_place(served, tmp_path):
    srv, url, _ = served
    srv.no_length, srv.drops, srv.drop_only = True, 1, "07_01.amc"
    with pytest.raises(
        DownloadError, match=r"07/07_01\.amc:\d+: .*(truncated|line break)"
    ) as e:
        download_cmu(7, [1], tmp_path, base_url=url, checksums={})
    assert "discarded" in str(e.value)
    folder = _folder(tmp_path)
    assert sorted(p.name for p in folder.iterdir()) == ["07.asf"]


@pytest.mark.timeout(30)
def test_cut_at_a_frame_boundary_fails_the_known_hash(served, tmp_path):
    srv, url, root = served
    full = root / "07" / "07_01.amc"
    sha = _sha(full)
    data = full.read_bytes()
    full.write_bytes(data[: data.index(b"\r\n200\r\n") + 2])  # frames 1-199 only
    with pytest.raises(ChecksumError, match=r"07_01\.amc: SHA-256 .* does not match"):
        download_cmu(7, [1], tmp_path, base_url=url, checksums={"07_01.amc": sha})
    assert not (_folder(tmp_path) / "07_01.amc").exists()


@pytest.mark.timeout(30)
def test_garbage_is_not_saved(served, tmp_path):
    _, url, root = served
    (root / "07" / "07_99.amc").write_bytes(b"<html>oops</html>\n")  # 18 bytes
    with pytest.raises(
        DownloadError,
        match=r"downloaded http://.*/07/07_99\.amc:1: missing ':FULLY-SPECIFIED'",
    ):
        download_cmu(7, [99], tmp_path, base_url=url)
    assert sorted(p.name for p in _folder(tmp_path).iterdir()) == ["07.asf"]
    (root / "07" / "07.asf").write_bytes(b"Service Unavailable\n")
    with pytest.raises(DownloadError, match=r"07\.asf:1: expected a ':section'"):
        download_cmu(7, [1], tmp_path / "other", base_url=url)
    assert not list(_folder(tmp_path / "other").iterdir())


@pytest.mark.timeout(30)
def test_amc_of_another_skeleton_is_rejected(served, tmp_path):
    _, url, root = served
    amc = root / "07" / "07_02.amc"
    amc.write_bytes(amc.read_bytes().replace(b"\nshin ", b"\nknee "))
    with pytest.raises(DownloadError, match=r"bone 'knee' is not in the skeleton"):
        download_cmu(7, [2], tmp_path, base_url=url)
    assert not (_folder(tmp_path) / "07_02.amc").exists()


@pytest.mark.timeout(30)
def test_checksum_mismatch(served, tmp_path):
    _, url, _ = served
    with pytest.raises(ChecksumError, match="does not match"):
        download_cmu(7, [], tmp_path, base_url=url, checksums={"07.asf": "0" * 64})
    assert not list(_folder(tmp_path).iterdir())


# -- files already in place --------------------------------------------------------
@pytest.mark.timeout(30)
def test_existing_file_failing_its_hash_is_replaced(served, tmp_path, tiny_skeleton):
    srv, url, root = served
    folder = _folder(tmp_path)
    folder.mkdir(parents=True)
    (folder / "07.asf").write_bytes(_older_asf(tiny_skeleton))  # parses, wrong file
    sums = {"07.asf": _sha(root / "07" / "07.asf")}
    download_cmu(7, [], tmp_path, base_url=url, checksums=sums)
    assert (folder / "07.asf").read_bytes() == (root / "07" / "07.asf").read_bytes()
    assert len(srv.requests) == 1


@pytest.mark.timeout(30)
def test_existing_file_that_does_not_parse_is_replaced(served, tmp_path):
    srv, url, root = served
    folder = _folder(tmp_path)
    download_cmu(7, [1], tmp_path, base_url=url, checksums={})
    good = (root / "07" / "07_01.amc").read_bytes()
    (folder / "07_01.amc").write_bytes(good[: len(good) // 2])  # cut short
    n = len(srv.requests)
    download_cmu(7, [1], tmp_path, base_url=url, checksums={})
    assert (folder / "07_01.amc").read_bytes() == good
    assert [p for p, _, _ in srv.requests[n:]] == ["/07/07_01.amc"]


@pytest.mark.timeout(30)
def test_existing_bad_file_and_failed_download_says_both(served, tmp_path):
    _, url, root = served
    folder = _folder(tmp_path)
    folder.mkdir(parents=True)
    (folder / "07_09.amc").write_bytes(b"junk\n")
    with pytest.raises(DownloadError, match=r"HTTP 404.*existing .*07_09\.amc failed"):
        download_cmu(7, [9], tmp_path, base_url=url, checksums={})


@pytest.fixture
def served35(tmp_path, data_dir):
    """The real 35.asf and 35_01.amc (copied to a temp site) behind a server."""
    root = tmp_path / "site35"
    (root / "35").mkdir(parents=True)
    for name in ("35.asf", "35_01.amc"):
        (root / "35" / name).write_bytes(
            (data_dir / "cmu/subject35" / name).read_bytes()
        )
    srv, url = _serve(root)
    yield srv, url, root
    srv.shutdown()
    srv.server_close()


@pytest.mark.timeout(30)
def test_real_35_downloads_and_a_wrong_existing_35_asf_is_replaced(
    served35, tmp_path, tiny_skeleton
):
    srv, url, root = served35
    folder = _folder(tmp_path, 35)
    folder.mkdir(parents=True)
    (folder / "35.asf").write_text(format_asf(tiny_skeleton))  # a valid ASF, not 35's
    paths = download_cmu(35, [1], tmp_path, base_url=url)  # default: known hashes
    for p in paths:
        assert _sha(p) == KNOWN_SHA256[p.name]
    assert [p for p, _, _ in srv.requests] == ["/35/35.asf", "/35/35_01.amc"]


@pytest.mark.timeout(30)
def test_lf_copy_of_a_known_file_is_accepted_offline(data_dir, tmp_path):
    folder = _folder(tmp_path, 35)
    folder.mkdir(parents=True)
    for name in ("35.asf", "35_01.amc"):
        crlf = (data_dir / "cmu/subject35" / name).read_bytes()
        (folder / name).write_bytes(crlf.replace(b"\r\n", b"\n"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens: any request would fail
    download_cmu(35, [1], tmp_path, base_url=f"http://127.0.0.1:{port}", timeout=5)


# -- the hash table ----------------------------------------------------------------
def _suite_cmu_files() -> set[str]:
    """Every ASF/AMC a shipped suite's datasets read, from their 'missing' errors."""
    suites = Path(rgp_zoo.__file__).parent / "suites"
    datasets = {
        d
        for f in suites.glob("*.toml")
        for g in tomllib.loads(f.read_text()).get("grid", [])
        for d in g.get("datasets", [])
        if d.startswith("cmu")
    }
    assert {"cmu_walk", "cmu_golf", "cmu_jump"} <= datasets
    names = set()
    for d in sorted(datasets):
        with pytest.raises(DatasetNotFoundError) as e:
            load_dataset(d, data_dir=Path("/nonexistent-rgp-zoo-data"))
        names |= set(re.findall(r"\b\d+(?:_\d+)?\.(?:asf|amc)\b", str(e.value)))
    return names


def test_every_file_a_suite_names_has_a_known_hash():
    names = _suite_cmu_files()
    assert {"35.asf", "35_08.amc", "64_10.amc", "118.asf", "118_30.amc"} <= names
    missing = sorted(n for n in names if n not in KNOWN_SHA256)
    assert not missing, f"no known SHA-256 for {missing}"
    assert set(CMU_LINES_SHA256) == set(KNOWN_SHA256)
    for sha in KNOWN_SHA256.values():
        assert re.fullmatch(r"[0-9a-f]{64}", sha)


def test_known_hashes_match_the_shared_data(data_dir):
    files = sorted((data_dir / "cmu").glob("subject*/*.[aA][sSmM][fFcC]"))
    assert len(files) >= 68
    for f in files:
        data = f.read_bytes()
        assert KNOWN_SHA256[f.name] == hashlib.sha256(data).hexdigest(), f
        assert CMU_LINES_SHA256[f.name] == _lines_sha256(data), f
    assert _lines_sha256(b"a \r\nb\r\n\r\n") == _lines_sha256(b"a\nb\n")


# -- errors before any download ----------------------------------------------------
@pytest.mark.timeout(30)
def test_http_404(served, tmp_path):
    _, url, _ = served
    with pytest.raises(DownloadError, match="HTTP 404"):
        download_cmu(7, [9], tmp_path, base_url=url, checksums={})


@pytest.mark.timeout(30)
def test_offline_is_a_clear_error(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once we leave: nothing listens there
    with pytest.raises(DownloadError, match=r"cannot reach .* offline"):
        download_cmu(7, [1], tmp_path, base_url=f"http://127.0.0.1:{port}", timeout=5)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="subject"):
        download_cmu(0, [1], tmp_path)
    with pytest.raises(ValueError, match="trial"):
        download_cmu(7, [-1], tmp_path)


def test_download_cmu_is_exported():
    import rgp_zoo.data.mocap as mocap

    assert mocap.download_cmu is download_cmu
