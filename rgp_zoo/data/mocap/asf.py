"""Acclaim ASF skeleton files: the reader (:func:`parse_asf`, :func:`read_asf`).

An ASF file describes a skeleton in its rest pose: the ``:units`` (mass, length in
inches × ``length``, angles in ``deg`` or ``rad``), the ``:root`` (channel order,
axis order, position and orientation), one ``begin … end`` block per bone in
``:bonedata`` (id, name, unit ``direction`` in world coordinates, ``length``,
``axis`` angles with their Euler order, ``dof`` list and ``limits``) and the
``:hierarchy`` (parent followed by its children, one parent per line). It is read
into a :class:`~rgp_zoo.data.mocap.skeleton.Skeleton` (whose docstring says how it
fixes the channel layout of an AMC frame) and written back by
:mod:`rgp_zoo.data.mocap.asf_writer`.

Parsing is O(number of lines), without recursion (a chain of thousands of bones
is fine); numbers must be plain finite decimals
(:func:`~rgp_zoo.data.mocap.textio.parse_number`); errors raise
:class:`MocapFormatError` with the file name and line number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rgp_zoo.data.mocap.errors import MocapFormatError
from rgp_zoo.data.mocap.skeleton import ROOT_TOKENS, Bone, Root, Skeleton
from rgp_zoo.data.mocap.textio import parse_number, read_text, strip_bom

__all__ = ["parse_asf", "read_asf"]

_DOF_TOKENS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
_AXIS_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


class _Lines:
    """Non-blank, comment-stripped lines with 1-based numbers."""

    def __init__(self, text: str) -> None:
        self.items: list[tuple[int, list[str], str]] = []
        for i, raw in enumerate(text.splitlines(), start=1):
            line = raw.split("#", 1)[0].strip()
            if line:
                self.items.append((i, line.split(), line))
        self.pos = 0

    def peek(self) -> tuple[int, list[str], str] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self) -> tuple[int, list[str], str]:
        item = self.items[self.pos]
        self.pos += 1
        return item


def _is_int(tok: str) -> bool:
    body = tok[1:] if tok[:1] in "+-" else tok
    return body.isascii() and body.isdigit()


def _floats(src: str, line: int, toks: list[str], n: int, what: str) -> np.ndarray:
    if len(toks) != n:
        raise MocapFormatError(
            src, line, f"{what} needs {n} number(s), got {len(toks)}"
        )
    return np.array([parse_number(t, src, line, what) for t in toks])


def _parse_units(src: str, lines: _Lines) -> dict:
    units: dict = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    while (item := lines.peek()) is not None and not item[1][0].startswith(":"):
        ln, toks, _ = lines.next()
        key = toks[0].lower()
        if len(toks) != 2:
            raise MocapFormatError(src, ln, f"units entry {key!r} needs one value")
        if key == "angle":
            if toks[1].lower() not in ("deg", "rad"):
                raise MocapFormatError(
                    src, ln, f"angle unit must be 'deg' or 'rad', got {toks[1]!r}"
                )
            units["angle"] = toks[1].lower()
        else:
            value = float(_floats(src, ln, toks[1:], 1, f"units {key}")[0])
            if key == "length" and value <= 0:
                raise MocapFormatError(src, ln, f"length unit must be > 0, got {value}")
            units[key] = value
    return units


def _parse_root(src: str, lines: _Lines) -> Root:
    order: tuple[str, ...] = ROOT_TOKENS
    axis = "XYZ"
    position = np.zeros(3)
    orientation = np.zeros(3)
    while (item := lines.peek()) is not None and not item[1][0].startswith(":"):
        ln, toks, _ = lines.next()
        key = toks[0].lower()
        if key == "order":
            order = tuple(t.upper() for t in toks[1:])
            bad = [t for t in order if t not in ROOT_TOKENS]
            if bad or len(set(order)) != len(order):
                raise MocapFormatError(
                    src,
                    ln,
                    f"root order must list distinct TX TY TZ RX RY RZ, got "
                    f"{' '.join(toks[1:])!r}",
                )
        elif key == "axis":
            axis = _axis_order(src, ln, toks[1:])
        elif key == "position":
            position = _floats(src, ln, toks[1:], 3, "root position")
        elif key == "orientation":
            orientation = _floats(src, ln, toks[1:], 3, "root orientation")
        else:
            raise MocapFormatError(src, ln, f"unknown :root entry {toks[0]!r}")
    return Root(order, axis, position, orientation)


def _axis_order(src: str, ln: int, toks: list[str]) -> str:
    if len(toks) != 1 or toks[0].upper() not in _AXIS_ORDERS:
        raise MocapFormatError(
            src,
            ln,
            f"axis order must be one of {', '.join(_AXIS_ORDERS)}, got "
            f"{' '.join(toks)!r}",
        )
    return toks[0].upper()


def _parse_limits(src: str, ln: int, text: str) -> list[tuple[float, float]]:
    toks = text.replace("(", " ").replace(")", " ").split()
    if len(toks) % 2:
        raise MocapFormatError(src, ln, "limits need (low high) pairs")
    out = []
    for lo, hi in zip(toks[::2], toks[1::2], strict=True):
        what = f"limit ({lo} {hi})"
        pair = (
            parse_number(lo, src, ln, what, allow_inf=True),
            parse_number(hi, src, ln, what, allow_inf=True),
        )
        out.append(pair)
    return out


def _parse_length(src: str, ln: int, toks: list[str]) -> float:
    """A bone's ``length`` line: one number ``>= 0``."""
    length = float(_floats(src, ln, toks[1:], 1, "length")[0])
    if length < 0:
        raise MocapFormatError(src, ln, f"bone length must be >= 0, got {length}")
    return length


def _parse_dof(src: str, ln: int, toks: list[str]) -> tuple[str, ...]:
    """A bone's ``dof`` line: distinct channel tokens, lower-cased."""
    dof = tuple(t.lower() for t in toks[1:])
    bad = [t for t in dof if t not in _DOF_TOKENS]
    if bad or not dof or len(set(dof)) != len(dof):
        raise MocapFormatError(
            src,
            ln,
            f"dof must list distinct {' '.join(_DOF_TOKENS)}, got "
            f"{' '.join(toks[1:])!r}",
        )
    return dof


def _parse_bone(src: str, lines: _Lines, begin_line: int) -> Bone:
    fields: dict = {}
    limits: list[tuple[float, float]] = []
    limits_line = begin_line
    while True:
        item = lines.peek()
        if item is None or item[1][0].startswith(":"):
            raise MocapFormatError(src, begin_line, "bone block has no 'end'")
        ln, toks, text = lines.next()
        key = toks[0].lower()
        if key == "end":
            break
        if key == "begin":
            raise MocapFormatError(
                src, ln, "'begin' inside a bone block (missing 'end')"
            )
        if key == "id":
            if len(toks) != 2 or not _is_int(toks[1]):
                raise MocapFormatError(src, ln, "bone id must be one integer")
            fields["id"] = int(toks[1])
        elif key == "name":
            if len(toks) != 2:
                raise MocapFormatError(src, ln, "bone name must be one word")
            fields["name"] = toks[1]
        elif key == "direction":
            d = _floats(src, ln, toks[1:], 3, "direction")
            fields["direction"] = d
        elif key == "length":
            fields["length"] = _parse_length(src, ln, toks)
        elif key == "axis":
            fields["axis"] = _floats(src, ln, toks[1:4], 3, "axis")
            fields["axis_order"] = _axis_order(src, ln, toks[4:])
        elif key == "dof":
            fields["dof"] = _parse_dof(src, ln, toks)
        elif key == "limits":
            limits_line = ln
            limits.extend(_parse_limits(src, ln, text[len(toks[0]) :]))
            while (nxt := lines.peek()) is not None and nxt[2].startswith("("):
                lines.next()
                limits.extend(_parse_limits(src, nxt[0], nxt[2]))
        elif key in ("bodymass", "cofmass"):
            fields[key] = _floats(src, ln, toks[1:], 1, key)
        else:
            raise MocapFormatError(src, ln, f"unknown bone entry {toks[0]!r}")
    for req in ("name", "direction", "length", "axis"):
        if req not in fields:
            raise MocapFormatError(src, begin_line, f"bone block lacks {req!r}")
    dof = fields.get("dof", ())
    if limits and len(limits) != len(dof):
        raise MocapFormatError(
            src,
            limits_line,
            f"bone {fields['name']!r} has {len(dof)} dof but {len(limits)} limits",
        )
    return Bone(
        id=fields.get("id", 0),
        name=fields["name"],
        direction=fields["direction"],
        length=fields["length"],
        axis=fields["axis"],
        axis_order=fields["axis_order"],
        dof=dof,
        limits=tuple(limits),
    )


def _parse_hierarchy(
    src: str, lines: _Lines, known: set[str]
) -> tuple[dict[str, tuple[str, ...]], dict[str, int]]:
    hierarchy: dict[str, tuple[str, ...]] = {}
    where: dict[str, int] = {}
    item = lines.peek()
    if item is None or item[1][0].lower() != "begin":
        raise MocapFormatError(
            src, item[0] if item else None, ":hierarchy needs 'begin'"
        )
    lines.next()
    while True:
        item = lines.peek()
        if item is None or item[1][0].startswith(":"):
            raise MocapFormatError(src, None, ":hierarchy has no 'end'")
        ln, toks, _ = lines.next()
        if toks[0].lower() == "end":
            break
        for name in toks:
            if name not in known:
                raise MocapFormatError(
                    src, ln, f"hierarchy refers to unknown bone {name!r}"
                )
        parent, children = toks[0], tuple(toks[1:])
        if parent in hierarchy:
            raise MocapFormatError(src, ln, f"bone {parent!r} has two hierarchy lines")
        hierarchy[parent] = children
        for c in children:
            if c == "root":
                raise MocapFormatError(src, ln, "'root' cannot be a child")
            if c in where:
                raise MocapFormatError(
                    src,
                    ln,
                    f"bone {c!r} has two parents (also on line {where[c]}); "
                    "the hierarchy must be a tree",
                )
            where[c] = ln
    return hierarchy, where


def _check_tree(
    src: str,
    hierarchy: dict[str, tuple[str, ...]],
    where: dict[str, int],
    bones: tuple[Bone, ...],
    end_line: int | None,
) -> None:
    """Every bone hangs from the root: O(J), no recursion (chains may be deep)."""
    parent = {c: p for p, cs in hierarchy.items() for c in cs}
    reached = {"root"}
    stack = ["root"]
    while stack:  # children have one parent each (checked), so no node twice
        for c in hierarchy.get(stack.pop(), ()):
            reached.add(c)
            stack.append(c)
    for b in bones:
        if b.name in reached:
            continue
        seen = {b.name}
        node = b.name
        while node in parent:  # walk up until the top of the detached piece
            node = parent[node]
            if node in seen:
                raise MocapFormatError(
                    src,
                    where.get(b.name, end_line),
                    f"the hierarchy has a cycle through bone {b.name!r}",
                )
            seen.add(node)
        raise MocapFormatError(
            src,
            where.get(b.name, end_line),
            f"bone {b.name!r} is not connected to the root in :hierarchy",
        )


def _section_lines(lines: _Lines) -> list[str]:
    """The raw lines up to the next ``:section`` keyword (``:documentation``)."""
    out = []
    while (nxt := lines.peek()) is not None and not nxt[1][0].startswith(":"):
        out.append(lines.next()[2])
    return out


def _parse_bonedata(src: str, lines: _Lines) -> list[Bone]:
    """The ``begin … end`` bone blocks of a ``:bonedata`` section."""
    bones = []
    while (nxt := lines.peek()) is not None and not nxt[1][0].startswith(":"):
        bln, btoks, _ = lines.next()
        if btoks[0].lower() != "begin":
            raise MocapFormatError(src, bln, f"expected 'begin', got {btoks[0]!r}")
        bones.append(_parse_bone(src, lines, bln))
    return bones


def _bone_names(src: str, ln: int, bones: list[Bone]) -> set[str]:
    """The bones' names, refusing duplicates and a bone called ``root``."""
    names = {b.name for b in bones}
    if len(names) != len(bones):
        dup = sorted(
            {b.name for b in bones if [c.name for c in bones].count(b.name) > 1}
        )
        raise MocapFormatError(src, ln, f"duplicate bone name(s): {', '.join(dup)}")
    if "root" in names:
        raise MocapFormatError(src, ln, "a bone may not be called 'root'")
    return names


def parse_asf(text: str, *, source: str | Path = "<string>") -> Skeleton:
    """Parse ASF text.

    Args:
        text: the file's contents (LF or CRLF; a leading byte-order mark is
            ignored).
        source: file name used in error messages.

    Raises:
        MocapFormatError: malformed file, with file name and line number; numbers
            must be plain finite decimals (no ``1_000``, ``nan`` or ``inf``; ``limits``
            may say ``inf``/``-inf``).

    """
    src = str(source)
    lines = _Lines(strip_bom(text))
    if not lines.items:
        raise MocapFormatError(src, None, "empty ASF file")
    name, version = "", "1.10"
    units: dict = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    root: Root | None = None
    bones: list[Bone] = []
    hierarchy: dict[str, tuple[str, ...]] | None = None
    where: dict[str, int] = {}
    doc: list[str] = []
    hierarchy_line: int | None = None
    while lines.peek() is not None:
        ln, toks, _ = lines.next()
        key = toks[0].lower()
        if not key.startswith(":"):
            raise MocapFormatError(
                src, ln, f"expected a ':section' keyword, got {toks[0]!r}"
            )
        if key == ":version":
            version = " ".join(toks[1:])
        elif key == ":name":
            name = " ".join(toks[1:])
        elif key == ":units":
            units = _parse_units(src, lines)
        elif key == ":documentation":
            doc.extend(_section_lines(lines))
        elif key == ":root":
            root = _parse_root(src, lines)
        elif key == ":bonedata":
            bones.extend(_parse_bonedata(src, lines))
        elif key == ":hierarchy":
            hierarchy_line = ln
            names = _bone_names(src, ln, bones)
            hierarchy, where = _parse_hierarchy(src, lines, names | {"root"})
        else:
            raise MocapFormatError(src, ln, f"unknown ASF section {toks[0]!r}")
    if root is None:
        raise MocapFormatError(src, None, "missing :root section")
    if hierarchy is None:
        raise MocapFormatError(src, None, "missing :hierarchy section")
    bones_t = tuple(bones)
    _check_tree(src, hierarchy, where, bones_t, hierarchy_line)
    return Skeleton(
        name=name,
        units=units,
        root=root,
        bones=bones_t,
        hierarchy=hierarchy,
        version=version,
        documentation=tuple(doc),
    )


def read_asf(path: str | Path) -> Skeleton:
    """Read an ASF file (see :func:`parse_asf`)."""
    path = Path(path)
    return parse_asf(read_text(path), source=path)
