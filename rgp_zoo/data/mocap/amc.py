"""Acclaim AMC motion files: reader, writer, the :class:`Motion` type, subsampling.

An AMC file is a header (``#`` comments, ``:FULLY-SPECIFIED`` and ``:DEGREES`` or
``:RADIANS``) followed by frames: a line with the frame number (1, 2, …) and one
line per bone, ``name v1 … vk`` with one value per dof of that bone. CMU files
have 29 bone lines and 62 values per frame at 120 Hz.

:class:`Motion` keeps the values ``(T, C)`` in the file's own bone order
(:attr:`Motion.bone_order`); :meth:`Motion.reorder` converts to any other order,
e.g. the depth-first skeleton order of the thesis (``motion.reorder(
skeleton.depth_first_bones)``).

Reading is one pass over the lines plus one vectorised float conversion (values
must be plain finite decimals: no ``1_000``, ``nan`` or ``inf``), about 0.1 s per
1000 CMU frames. Writing uses the shortest round-trip representation
of each float, so read → write → read is exact.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, overload

import numpy as np

from rgp_zoo.data.mocap.errors import MocapFormatError
from rgp_zoo.data.mocap.textio import (
    number_problem,
    plain_decimals,
    read_text,
    strip_bom,
)

if TYPE_CHECKING:
    from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = [
    "CMU_FRAME_RATE",
    "Motion",
    "format_amc",
    "parse_amc",
    "read_amc",
    "sample_every",
    "write_amc",
]

CMU_FRAME_RATE = 120.0


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion: per-frame channel values.

    Attributes:
        values: ``(T, C)`` float64; translations in ASF length units, angles in
            ``angle_unit``.
        bones: ``(bone, dofs)`` per bone in column order; ``dofs`` are the channel
            names (``"rx"``…) when a skeleton was given, else ``"0"``, ``"1"``….
        frame_rate: frames per second (Hz).
        name: e.g. ``"35_01"``.
        angle_unit: ``"deg"`` or ``"rad"``.
        comments: the header's ``#`` lines, written back by :func:`write_amc`.
        skeleton: the skeleton used to read it, if any.

    """

    values: np.ndarray
    bones: tuple[tuple[str, tuple[str, ...]], ...]
    frame_rate: float = CMU_FRAME_RATE
    name: str = "motion"
    angle_unit: str = "deg"
    comments: tuple[str, ...] = ()
    skeleton: Skeleton | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64)
        n = sum(len(d) for _, d in self.bones)
        if values.ndim != 2 or values.shape[1] != n:
            raise ValueError(
                f"motion {self.name!r}: values must be (T, {n}) for its bones, got "
                f"shape {values.shape}"
            )
        object.__setattr__(self, "values", values)

    @property
    def T(self) -> int:  # noqa: N802 - the maths' name
        """Number of frames."""
        return int(self.values.shape[0])

    @property
    def bone_order(self) -> tuple[str, ...]:
        """Bone names in column order."""
        return tuple(b for b, _ in self.bones)

    @property
    def channel_names(self) -> tuple[str, ...]:
        """``"bone.dof"`` per column, e.g. ``"root.tx"``, ``"lfemur.rx"``."""
        return tuple(f"{b}.{d}" for b, ds in self.bones for d in ds)

    def reorder(self, bone_order: SequenceABC[str]) -> Motion:
        """Return the same motion with columns grouped in ``bone_order``.

        Raises:
            ValueError: ``bone_order`` is not a permutation of :attr:`bone_order`.

        """
        order = tuple(bone_order)
        if sorted(order) != sorted(self.bone_order):
            raise ValueError(
                f"motion {self.name!r}: bone order must be a permutation of "
                f"{self.bone_order}, got {order}"
            )
        start, pos = {}, 0
        for b, ds in self.bones:
            start[b] = (pos, len(ds))
            pos += len(ds)
        cols = np.concatenate(
            [np.arange(s, s + k) for s, k in (start[b] for b in order)]
        )
        dofs = dict(self.bones)
        return replace(
            self, values=self.values[:, cols], bones=tuple((b, dofs[b]) for b in order)
        )

    def in_skeleton_order(self) -> Motion:
        """Columns in the skeleton's depth-first order (needs :attr:`skeleton`)."""
        if self.skeleton is None:
            raise ValueError(
                f"motion {self.name!r} was read without a skeleton; pass one to "
                "read_amc or use reorder(bone_order)"
            )
        return self.reorder(self.skeleton.depth_first_bones)


@overload
def sample_every(x: Motion, every: int, *, offset: int = 0) -> Motion: ...
@overload
def sample_every(x: np.ndarray, every: int, *, offset: int = 0) -> np.ndarray: ...
def sample_every(x, every, *, offset=0):  # noqa: ANN001, ANN201 - overloads above
    """Keep every ``every``-th frame starting at ``offset`` (MATLAB's ``1:every:end``).

    The literature takes frames 1, 5, 9, … of the 120 Hz CMU files (``every=4``,
    30 Hz); a :class:`Motion`'s frame rate is divided accordingly.

    Args:
        x: a :class:`Motion` or an array ``(T, …)``.
        every: keep one frame in ``every`` (≥ 1).
        offset: index of the first kept frame (0-based).

    Returns:
        The same type with ``ceil((T - offset) / every)`` frames.

    """
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    if int(offset) != offset or offset < 0:
        raise ValueError(f"offset must be a non-negative integer, got {offset!r}")
    if isinstance(x, Motion):
        return replace(
            x, values=x.values[offset::every], frame_rate=x.frame_rate / every
        )
    return np.asarray(x)[offset::every]


# ----------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------
def _is_frame_number(tok: str) -> bool:
    return tok.isascii() and tok.isdigit()


def _locate_bad_value(
    src: str, lines: list[str], start: int, stop: int
) -> MocapFormatError:
    """The error for the first value in ``lines[start:stop]`` that is not plain."""
    for j in range(start, stop):
        parts = lines[j].split()
        if not parts or _is_frame_number(parts[0]):
            continue
        for tok in parts[1:]:
            problem = number_problem(tok)
            if problem is not None:
                return MocapFormatError(src, j + 1, f"{problem} for bone {parts[0]!r}")
    return MocapFormatError(src, None, "a value is not a plain finite number")


def _parse_header(src: str, lines: list[str]) -> tuple[list[str], str, int]:
    """The header's comments, its angle unit and the index of its first frame line.

    Raises:
        MocapFormatError: an unknown ``:`` keyword, an empty file, a missing
            ``:FULLY-SPECIFIED`` or ``:DEGREES``/``:RADIANS`` line, no frames.
    """
    n = len(lines)
    comments: list[str] = []
    fully = False
    unit: str | None = None
    i = 0
    while i < n:
        s = lines[i].strip()
        if not s:
            i += 1
            continue
        if s.startswith("#"):
            comments.append(s)
        elif s.startswith(":"):
            kw = s.split()[0].upper()
            if kw == ":FULLY-SPECIFIED":
                fully = True
            elif kw in (":DEGREES", ":RADIANS"):
                unit = "deg" if kw == ":DEGREES" else "rad"
            else:
                raise MocapFormatError(src, i + 1, f"unknown AMC header keyword {kw!r}")
        else:
            break
        i += 1
    if not any(line.strip() for line in lines):
        raise MocapFormatError(src, None, "empty file")
    if not fully:
        raise MocapFormatError(
            src, i + 1, "missing ':FULLY-SPECIFIED' header before the first frame"
        )
    if unit is None:
        raise MocapFormatError(
            src,
            i + 1,
            "missing ':DEGREES' (or ':RADIANS') header before the first frame",
        )
    if i >= n:
        raise MocapFormatError(src, n, "no frames after the header")
    return comments, unit, i


@dataclass
class _FrameScan:
    """One pass over the frame lines: the values as text and each frame's layout.

    Attributes:
        src: the source name for error messages.
        lines: the file's lines.
        skeleton: the skeleton bone lines are checked against, if any.
        ndof: values per bone (the skeleton's, else frame 1's).
        layout: the bone order of frame 1 (``None`` until frame 1 is closed).
        tokens: every value token, frame after frame.
        frame_tokens_start: index into ``tokens`` where each frame starts.
        frame_lines: 0-based line index of each frame number.
        reorder: frame index → its bone order, where it differs from frame 1's.
        cur: the bones of the frame being read (``None`` before frame 1).
        expected: the next frame number.
    """

    src: str
    lines: list[str]
    skeleton: Skeleton | None
    ndof: dict[str, int] = field(default_factory=dict)
    layout: tuple[str, ...] | None = None
    tokens: list[str] = field(default_factory=list)
    frame_tokens_start: list[int] = field(default_factory=list)
    frame_lines: list[int] = field(default_factory=list)
    reorder: dict[int, list[str]] = field(default_factory=dict)
    cur: list[str] | None = None
    expected: int = 1

    def __post_init__(self) -> None:
        if self.skeleton is not None:
            sk = self.skeleton
            self.ndof = {b: len(sk.dof(b)) for b in sk.depth_first_bones}

    def run(self, start: int) -> int | None:
        """Read the frames from line ``start``; the truncated frame's line, if any."""
        src, lines = self.src, self.lines
        n = len(lines)
        try:
            last_content = max(j for j in range(n) if lines[j].strip())
            for j in range(start, n):
                parts = lines[j].split()
                if not parts:
                    continue
                head = parts[0]
                if head[0].isdigit() or head[0] in "+-.":
                    self._frame_number(j, parts)
                else:
                    self._bone_line(j, parts, last_content)
            if self.cur is None:
                raise MocapFormatError(src, start + 1, "no frames after the header")
            self._close_frame(at_end=True)
        except _Truncated as t:
            return t.line
        return None

    def _frame_number(self, j: int, parts: list[str]) -> None:
        """Line ``j`` holds a frame number: close the frame before, open the next."""
        head = parts[0]
        if not _is_frame_number(head) or len(parts) != 1:
            raise MocapFormatError(
                self.src,
                j + 1,
                f"expected a frame number or a bone line, got "
                f"{self.lines[j].strip()[:60]!r}",
            )
        num = int(head)
        if self.cur is not None:
            self._close_frame(at_end=False)
        expected = self.expected
        if num != expected:
            if num < expected:
                msg = f"frame {num} out of order (expected frame {expected})"
            else:
                msg = (
                    f"frame(s) {expected}"
                    + (f"-{num - 1}" if num - 1 > expected else "")
                    + f" missing (found frame {num}, expected {expected})"
                )
            raise MocapFormatError(self.src, j + 1, msg)
        self.expected += 1
        self.frame_lines.append(j)
        self.frame_tokens_start.append(len(self.tokens))
        self.cur = []

    def _bone_line(self, j: int, parts: list[str], last_content: int) -> None:
        """Line ``j`` is ``bone v1 … vk``: check the bone and its value count."""
        src, head, ndof, cur = self.src, parts[0], self.ndof, self.cur
        if cur is None:
            raise MocapFormatError(
                src, j + 1, f"bone line {head!r} before the first frame number"
            )
        if self.skeleton is not None:
            want = ndof.get(head)
            if want is None:
                raise MocapFormatError(
                    src,
                    j + 1,
                    f"bone {head!r} is not in the skeleton "
                    f"{self.skeleton.name!r} (or has no dof)",
                )
        elif self.layout is not None:
            want = ndof.get(head)
            if want is None:
                raise MocapFormatError(src, j + 1, f"bone {head!r} is not in frame 1")
        else:
            want = len(parts) - 1
            if head in ndof:
                want = ndof[head]
            else:
                ndof[head] = want
        if head in cur:
            raise MocapFormatError(
                src, j + 1, f"bone {head!r} appears twice in frame {self.expected - 1}"
            )
        if len(parts) - 1 != want:
            if j == last_content and len(parts) - 1 < want:
                raise _Truncated(self.frame_lines[-1])
            raise MocapFormatError(
                src,
                j + 1,
                f"bone {head!r} needs {want} value(s), got {len(parts) - 1}",
            )
        cur.append(head)
        self.tokens.extend(parts[1:])

    def _close_frame(self, at_end: bool) -> None:
        """Check the frame just read against frame 1 (or make it the layout)."""
        cur, src = self.cur, self.src
        assert cur is not None
        k = len(self.frame_lines) - 1
        line = self.frame_lines[k] + 1
        if self.layout is None:
            if self.skeleton is not None:
                missing = [b for b in self.ndof if b not in cur]
                if missing and not at_end:
                    raise MocapFormatError(
                        src,
                        line,
                        f"frame 1 lacks bone(s) {', '.join(missing)} of the skeleton",
                    )
                if missing:
                    raise _Truncated(self.frame_lines[k])
            if not cur:
                if at_end:
                    raise _Truncated(self.frame_lines[k])
                raise MocapFormatError(src, line, "frame 1 has no bone lines")
            self.layout = tuple(cur)
            return
        layout = self.layout
        if tuple(cur) == layout:
            return
        if len(cur) < len(layout) and set(cur) <= set(layout):
            if at_end:
                raise _Truncated(self.frame_lines[k])
            missing = [b for b in layout if b not in cur]
            raise MocapFormatError(
                src, line, f"frame {k + 1} lacks bone(s) {', '.join(missing)}"
            )
        extra = [b for b in cur if b not in layout]
        if extra:
            raise MocapFormatError(
                src,
                line,
                f"frame {k + 1} has bone(s) {', '.join(extra)} that frame 1 lacks",
            )
        self.reorder[k] = list(cur)

    def drop_last(self, truncated_line: int, drop_truncated: bool) -> None:
        """Drop the truncated last frame, or raise unless ``drop_truncated``."""
        if not drop_truncated:
            raise MocapFormatError(
                self.src,
                truncated_line + 1,
                f"the last frame ({len(self.frame_lines)}) is truncated; pass "
                "drop_truncated=True to read_amc to drop it",
            )
        del self.tokens[self.frame_tokens_start[-1] :]
        self.frame_lines.pop()
        self.frame_tokens_start.pop()
        if not self.frame_lines:
            raise MocapFormatError(self.src, truncated_line + 1, "no complete frame")


def _frame_values(scan: _FrameScan, start: int) -> np.ndarray:
    """The scanned tokens as ``(T, C)`` floats in frame 1's bone order.

    Raises:
        MocapFormatError: at the first value that is not a plain finite decimal.
    """
    assert scan.layout is not None
    width = sum(scan.ndof[b] for b in scan.layout)
    n = len(scan.lines)
    # one vectorised conversion; NumPy, like float(), takes '1_000', 'nan', 'inf'
    # and non-ASCII digits, so a character check follows (plain decimals only)
    try:
        flat = np.array(scan.tokens, dtype=np.float64)
    except ValueError:
        raise _locate_bad_value(scan.src, scan.lines, start, n) from None
    if not np.isfinite(flat).all() or not plain_decimals(scan.tokens):
        raise _locate_bad_value(scan.src, scan.lines, start, n)
    values = flat.reshape(len(scan.frame_lines), width)
    if scan.reorder:
        _apply_reorder(values, scan.layout, scan.ndof, scan.reorder)
    return values


def parse_amc(
    text: str,
    skeleton: Skeleton | None = None,
    *,
    source: str | Path = "<string>",
    name: str | None = None,
    frame_rate: float = CMU_FRAME_RATE,
    drop_truncated: bool = False,
) -> Motion:
    """Parse AMC text (see :func:`read_amc`).

    Four steps: the header (:func:`_parse_header`), one pass over the frame lines
    (:class:`_FrameScan`), dropping a truncated last frame, and one vectorised
    float conversion (:func:`_frame_values`).
    """
    src = str(source)
    lines = strip_bom(text).splitlines()
    comments, unit, start = _parse_header(src, lines)
    scan = _FrameScan(src, lines, skeleton)
    truncated_line = scan.run(start)
    if truncated_line is not None:
        scan.drop_last(truncated_line, drop_truncated)
    values = _frame_values(scan, start)
    layout, ndof = scan.layout, scan.ndof
    assert layout is not None
    if skeleton is not None:
        bones = tuple((b, skeleton.dof(b)) for b in layout)
    else:
        bones = tuple((b, tuple(str(d) for d in range(ndof[b]))) for b in layout)
    return Motion(
        values=values,
        bones=bones,
        frame_rate=frame_rate,
        name=name if name is not None else Path(src).stem,
        angle_unit=unit,
        comments=tuple(comments),
        skeleton=skeleton,
    )


class _Truncated(Exception):  # noqa: N818 - internal control flow, never escapes
    def __init__(self, line: int) -> None:
        self.line = line


def _apply_reorder(
    values: np.ndarray,
    layout: tuple[str, ...],
    ndof: dict[str, int],
    reorder: dict[int, list[str]],
) -> None:
    """Put frames whose bones came in another order into frame 1's order."""
    for k, order in reorder.items():
        row = values[k].copy()
        pieces, pos = {}, 0
        for b in order:
            pieces[b] = row[pos : pos + ndof[b]]
            pos += ndof[b]
        values[k] = np.concatenate([pieces[b] for b in layout])


def read_amc(
    path: str | Path,
    skeleton: Skeleton | None = None,
    *,
    frame_rate: float = CMU_FRAME_RATE,
    drop_truncated: bool = False,
) -> Motion:
    """Read an AMC file.

    Args:
        path: the ``.amc`` file (LF or CRLF line endings).
        skeleton: if given, every bone must be one of its bones with dofs, carry
            exactly its number of values, and frame 1 must list them all; channel
            names then come from its dof lists. Without it, frame 1 defines the
            layout.
        frame_rate: the capture rate in Hz (AMC files do not store it; CMU: 120).
        drop_truncated: drop an incomplete last frame instead of raising.

    Returns:
        The :class:`Motion`, columns in the file's bone order, named after the file
        stem.

    Raises:
        MocapFormatError: with file name and line number — missing
            ``:FULLY-SPECIFIED``/``:DEGREES`` header, unknown bone, wrong number of
            values, a value that is not a plain finite decimal (``abc``, ``1_000``,
            ``nan``, ``inf``, ``1e999``), frame numbers out of order or missing, a
            truncated last frame (unless ``drop_truncated``), empty or binary file.
            A leading UTF-8 byte-order mark is ignored.

    """
    path = Path(path)
    return parse_amc(
        read_text(path),
        skeleton,
        source=path,
        frame_rate=frame_rate,
        drop_truncated=drop_truncated,
    )


# ----------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------
def format_amc(motion: Motion, *, precision: int | None = None) -> str:
    """AMC text for ``motion`` (LF line endings).

    Args:
        motion: what to write.
        precision: significant digits per value; ``None`` (default) writes the
            shortest text that reads back to the identical float.

    """
    fmt = repr if precision is None else (lambda v: f"{v:.{precision}g}")
    unit = ":DEGREES" if motion.angle_unit == "deg" else ":RADIANS"
    out = [*motion.comments, ":FULLY-SPECIFIED", unit]
    spans, pos = [], 0
    for b, ds in motion.bones:
        spans.append((b, pos, pos + len(ds)))
        pos += len(ds)
    for t, row in enumerate(motion.values.tolist(), start=1):
        out.append(str(t))
        for b, a, z in spans:
            out.append(b + " " + " ".join(map(fmt, row[a:z])))
    out.append("")
    return "\n".join(out)


def write_amc(
    path: str | Path,
    motion: Motion,
    *,
    precision: int | None = None,
    newline: str = "\n",
) -> None:
    """Write ``motion`` as an AMC file.

    Args:
        path: destination.
        motion: what to write (frames numbered from 1).
        precision: see :func:`format_amc`.
        newline: LF (default) or CRLF (CMU's originals use CRLF).

    """
    if newline not in ("\n", "\r\n"):
        raise ValueError(f"newline must be '\\n' or '\\r\\n', got {newline!r}")
    Path(path).write_text(
        format_amc(motion, precision=precision), encoding="utf-8", newline=newline
    )
