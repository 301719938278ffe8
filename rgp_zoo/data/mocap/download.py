"""Download original CMU ASF/AMC files, checked before they are put in place.

``download_cmu(subject, trials, dest)`` fetches
``{base_url}/NN/NN.asf`` and ``{base_url}/NN/NN_TT.amc`` (``base_url`` defaults to
``http://mocap.cs.cmu.edu/subjects``) into ``dest/cmu/subjectNN/`` — the layout the
dataset registry reads, so ``load_dataset(..., data_dir=dest)`` works afterwards.

What it guarantees:

* **Nothing unchecked under a file's name.** Each file is streamed to
  ``.NAME.part`` beside its destination and renamed into place (atomic on one file
  system) only once (1) its length is the server's (``Content-Length``, or the
  ``Content-Range`` total when resuming; a chunked reply cut short raises in
  ``http.client`` and is resumed), (2) its SHA-256 matches where one is known
  (:data:`KNOWN_SHA256`: every file the shipped suites name, see
  :mod:`rgp_zoo.data.mocap.cmu_sha256`), and (3) it parses: the ASF with
  :func:`~rgp_zoo.data.mocap.asf.parse_asf`, each AMC with
  :func:`~rgp_zoo.data.mocap.amc.parse_amc` against the subject's skeleton (the ASF
  comes first), last frame complete, text ending in a line break. A reply without
  ``Content-Length`` that stops early is caught by (2) or (3); the one gap is a
  file without a known hash cut exactly at a frame boundary.
* **Files already there are checked on every call**: by hash when known, else by
  parsing; one that fails is downloaded again (and replaced only by a checked one).
* **A ``.part`` is resumed only against the same file.** When a download starts,
  the server's strong ``ETag`` or ``Last-Modified`` and the file's length are saved
  in ``.NAME.part.json``; a resume sends ``Range`` with ``If-Range`` and appends
  only to a ``206`` reply with the same validator, start and total length. A
  ``.part`` without that record, a ``200`` reply to the range request, a different
  validator or a ``416`` all discard the ``.part`` and start from zero.

Failures raise :class:`~rgp_zoo.data.mocap.errors.DownloadError` (or its
:class:`~rgp_zoo.data.mocap.errors.ChecksumError`) naming the URL or file and what
was wrong.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import os
import re
import socket
import urllib.error
import urllib.request
from collections.abc import Iterable, Mapping
from pathlib import Path

from rgp_zoo.data.mocap.amc import parse_amc
from rgp_zoo.data.mocap.asf import parse_asf
from rgp_zoo.data.mocap.cmu_sha256 import CMU_LINES_SHA256, CMU_SHA256
from rgp_zoo.data.mocap.errors import ChecksumError, DownloadError, MocapFormatError
from rgp_zoo.data.mocap.skeleton import Skeleton
from rgp_zoo.data.mocap.textio import decode_text

__all__ = ["CMU_BASE_URL", "KNOWN_SHA256", "cmu_file_names", "download_cmu"]

CMU_BASE_URL = "http://mocap.cs.cmu.edu/subjects"

#: SHA-256 of the bytes of CMU files (file name -> hex digest); see
#: :mod:`rgp_zoo.data.mocap.cmu_sha256` for where each value comes from.
KNOWN_SHA256: Mapping[str, str] = CMU_SHA256

_CHUNK = 1 << 16
_CONTENT_RANGE = re.compile(r"bytes (\d+)-(\d+)/(\d+|\*)\Z")


def cmu_file_names(subject: int, trials: Iterable[int]) -> list[str]:
    """``["NN.asf", "NN_TT.amc", …]`` for a subject and its trials."""
    if int(subject) != subject or subject < 1:
        raise ValueError(f"subject must be a positive integer, got {subject!r}")
    names = [f"{subject:02d}.asf"]
    for t in trials:
        if int(t) != t or t < 1:
            raise ValueError(f"trial numbers must be positive integers, got {t!r}")
        names.append(f"{subject:02d}_{t:02d}.amc")
    return names


# ----------------------------------------------------------------------------------
# checking a file's bytes
# ----------------------------------------------------------------------------------
def _lines_sha256(data: bytes) -> str:
    """SHA-256 of the lines: LF endings, trailing blanks and blank last lines gone."""
    lines = [ln.rstrip(b" \t\r") for ln in data.split(b"\n")]
    while lines and not lines[-1]:
        lines.pop()
    return hashlib.sha256(b"\n".join(lines) + b"\n").hexdigest()


def _hash_problem(data: bytes, sha256: str | None, lines_sha256: str | None) -> str:
    """Why ``data`` fails its known hash ('' when it passes or none is known)."""
    if sha256 is None:
        return ""
    digest = hashlib.sha256(data).hexdigest()
    if digest == sha256:
        return ""
    if lines_sha256 is not None and _lines_sha256(data) == lines_sha256:
        return ""  # same lines; only line endings or trailing blanks differ
    return f"SHA-256 {digest} does not match the known {sha256}"


def _parse(data: bytes, name: str, where: str, skeleton: Skeleton | None) -> object:
    """Parse ``data`` as the ASF/AMC ``name``; raise :class:`MocapFormatError`."""
    text = decode_text(data, where)
    if not text.endswith("\n"):
        raise MocapFormatError(
            where,
            text.count("\n") + 1,
            "the file does not end with a line break (cut short?)",
        )
    if name.endswith(".asf"):
        return parse_asf(text, source=where)
    return parse_amc(text, skeleton, source=where)


# ----------------------------------------------------------------------------------
# fetching into .part
# ----------------------------------------------------------------------------------
def _discard(*paths: Path) -> None:
    for p in paths:
        p.unlink(missing_ok=True)


def _read_record(record: Path, url: str) -> dict | None:
    """The validator record of a ``.part``, if it is one for ``url`` and usable."""
    try:
        info = json.loads(record.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or info.get("url") != url:
        return None
    if not (info.get("etag") or info.get("last_modified")):
        return None  # nothing to tell this file from another: cannot resume
    total = info.get("total")
    if total is not None and not isinstance(total, int):
        return None
    return info


def _int_header(url: str, headers: http.client.HTTPMessage, key: str) -> int | None:
    value = headers.get(key)
    if value is None:
        return None
    if not value.strip().isdigit():
        raise DownloadError(f"{url}: malformed {key} header {value!r}")
    return int(value)


def _strong_etag(headers: http.client.HTTPMessage) -> str | None:
    etag = headers.get("ETag")
    return etag if etag and not etag.startswith("W/") else None


def _same_file(info: dict, headers: http.client.HTTPMessage, total: int | None) -> bool:
    """Whether a 206 reply comes from the file the ``.part`` was started from."""
    if info.get("etag"):
        same = _strong_etag(headers) == info["etag"]
    else:
        same = headers.get("Last-Modified") == info["last_modified"]
    known = info.get("total")
    return same and (known is None or total is None or known == total)


def _fetch_once(url: str, part: Path, record: Path, timeout: float) -> None:
    """One request (two when the ``.part`` turns out stale); raise on failure."""
    while True:
        info = _read_record(record, url) if part.exists() else None
        if info is None:
            _discard(part, record)
        have = part.stat().st_size if info is not None else 0
        total = info.get("total") if info is not None else None
        if have and total is not None:
            if have == total:
                return  # complete; checked by the caller
            if have > total:
                _discard(part, record)
                continue
        if _request(url, part, record, timeout, info if have else None):
            return


def _request(
    url: str, part: Path, record: Path, timeout: float, info: dict | None
) -> bool:
    """Fetch ``url`` into ``part`` (resuming when ``info``); False: start over."""
    have = part.stat().st_size if info is not None else 0
    req = urllib.request.Request(
        url, headers={"User-Agent": "rgp_zoo", "Accept-Encoding": "identity"}
    )
    if info is not None:
        req.add_header("Range", f"bytes={have}-")
        req.add_header("If-Range", info.get("etag") or info["last_modified"])
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)  # noqa: S310 - http(s) only
    except urllib.error.HTTPError as e:
        if e.code == 416 and info is not None:  # the .part is no prefix of the file
            _discard(part, record)
            return False
        raise DownloadError(f"{url}: HTTP {e.code} {e.reason}") from None
    with resp:
        length = _int_header(url, resp.headers, "Content-Length")
        if resp.status == 206:
            if info is None:
                raise DownloadError(f"{url}: HTTP 206 to a request without Range")
            value = (resp.headers.get("Content-Range") or "").strip()
            m = _CONTENT_RANGE.match(value)
            if m is None:
                raise DownloadError(f"{url}: malformed Content-Range {value!r}")
            total = None if m[3] == "*" else int(m[3])
            if int(m[1]) != have or not _same_file(info, resp.headers, total):
                _discard(part, record)  # another version of the file: start over
                return False
            mode = "ab"
        elif resp.status == 200:  # also the answer to a Range the server ignored
            total = length
            record.write_text(
                json.dumps(
                    {
                        "url": url,
                        "etag": _strong_etag(resp.headers),
                        "last_modified": resp.headers.get("Last-Modified"),
                        "total": total,
                    }
                ),
                encoding="utf-8",
            )
            mode = "wb"
        else:
            raise DownloadError(f"{url}: unexpected HTTP {resp.status} {resp.reason}")
        got = 0
        with part.open(mode) as f:
            try:
                while chunk := resp.read(_CHUNK):
                    f.write(chunk)
                    got += len(chunk)
            except http.client.IncompleteRead as e:  # cut short (chunked, or by length)
                f.write(e.partial)  # keep what did arrive, to resume from
                raise
    if length is not None and got < length:
        raise http.client.IncompleteRead(b"", length - got)
    size = part.stat().st_size
    if total is not None and size != total:
        _discard(part, record)
        raise DownloadError(
            f"{url}: received {size} bytes but the server gave the file's length as "
            f"{total}; the partial file was discarded"
        )
    return True


def _download_one(
    url: str,
    target: Path,
    check: tuple[str | None, str | None, Skeleton | None],
    timeout: float,
    retries: int,
) -> object:
    """Download, check and rename into place; return the parsed file."""
    part = target.with_name(f".{target.name}.part")
    record = part.with_name(part.name + ".json")
    last: BaseException | None = None
    for _ in range(retries + 1):
        try:
            _fetch_once(url, part, record, timeout)
            last = None
            break
        except DownloadError:
            raise
        except urllib.error.URLError as e:
            reason = e.reason
            if isinstance(reason, (ConnectionRefusedError, socket.gaierror)):
                raise DownloadError(
                    f"cannot reach {url} ({reason}); are you offline? Download the "
                    f"file by hand into {target.parent} or point $RGP_ZOO_DATA / "
                    "data_dir at a folder that holds it"
                ) from None
            last = e
        except (http.client.HTTPException, OSError) as e:
            last = e  # dropped connection or timeout: resume from the .part
    if last is not None:
        raise DownloadError(
            f"{url}: download failed after {retries + 1} attempt(s) ({last!r}); the "
            f"partial file {part} is kept and will be resumed next time"
        ) from last
    sha256, lines_sha256, skeleton = check
    data = part.read_bytes()
    problem = _hash_problem(data, sha256, lines_sha256)
    if problem:
        _discard(part, record)
        raise ChecksumError(f"{url}: {problem}; the download was discarded")
    try:
        parsed = _parse(data, target.name, url, skeleton)
    except MocapFormatError as e:
        _discard(part, record)
        raise DownloadError(
            f"downloaded {e}; not a valid {target.suffix[1:].upper()} file, the "
            f"download was discarded and {target} not written"
        ) from e
    os.replace(part, target)
    record.unlink(missing_ok=True)
    return parsed


def _check_existing(
    target: Path, check: tuple[str | None, str | None, Skeleton | None]
) -> tuple[str, object]:
    """``(problem, parsed)`` of a file already in place (problem '' when valid).

    The hash decides when one is known (an AMC is then not parsed: ``parsed`` is
    ``None``); otherwise, and always for the ASF (whose skeleton the AMCs need),
    the file must parse.
    """
    sha256, lines_sha256, skeleton = check
    data = target.read_bytes()
    problem = _hash_problem(data, sha256, lines_sha256)
    if problem:
        return problem, None
    if sha256 is not None and target.suffix == ".amc":
        return "", None
    try:
        return "", _parse(data, target.name, str(target), skeleton)
    except MocapFormatError as e:
        return str(e), None


def download_cmu(
    subject: int,
    trials: Iterable[int],
    dest: str | Path,
    *,
    base_url: str = CMU_BASE_URL,
    checksums: Mapping[str, str] | None = None,
    timeout: float = 30.0,
    retries: int = 3,
) -> list[Path]:
    """Download a CMU subject's ASF and the given trials' AMC files, all checked.

    Files already in ``dest`` are checked again (hash when known, else parsed) and
    downloaded again if they fail; see the module docstring for every check.

    Args:
        subject: CMU subject number, e.g. 35.
        trials: trial numbers, e.g. ``range(1, 9)``.
        dest: data directory; files go to ``dest/cmu/subjectNN/``.
        base_url: server root (a local mirror or test server).
        checksums: file name → SHA-256 of its bytes; default :data:`KNOWN_SHA256`
            (which also accepts a copy whose lines match but whose line endings or
            trailing blanks differ). Files without an entry are checked by parsing
            only.
        timeout: seconds per socket operation.
        retries: extra attempts per file after a dropped connection (each resumes).

    Returns:
        The paths of the (now present and checked) files, ASF first.

    Raises:
        DownloadError: server unreachable (offline), HTTP error, the connection
            kept dropping (the ``.part`` file is kept for the next call), a length
            that differs from the server's, or a file that does not parse (the
            message gives the URL, line and reason).
        ChecksumError: a finished download does not match its known SHA-256.

    """
    if checksums is None:
        sums: Mapping[str, str] = KNOWN_SHA256
        lines: Mapping[str, str] = CMU_LINES_SHA256
    else:
        sums, lines = checksums, {}
    folder = Path(dest) / "cmu" / f"subject{subject:02d}"
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    skeleton: Skeleton | None = None
    for name in cmu_file_names(subject, trials):
        target = folder / name
        check = (sums.get(name), lines.get(name), skeleton)
        problem, parsed = "missing", None
        if target.exists():
            problem, parsed = _check_existing(target, check)
        if problem:
            url = f"{base_url.rstrip('/')}/{subject:02d}/{name}"
            try:
                parsed = _download_one(url, target, check, timeout, retries)
            except DownloadError as e:
                if problem == "missing":
                    raise
                raise type(e)(
                    f"{e} (the existing {target} failed its check: {problem})"
                ) from e
        if isinstance(parsed, Skeleton):
            skeleton = parsed
        out.append(target)
    return out
