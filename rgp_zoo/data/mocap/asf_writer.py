"""Acclaim ASF skeleton files: the writer (:func:`format_asf`, :func:`write_asf`).

ASF text of a :class:`~rgp_zoo.data.mocap.skeleton.Skeleton`, with LF line
endings, that :func:`~rgp_zoo.data.mocap.asf.parse_asf` reads back: every number
is written as the :func:`repr` of a float, so numbers round-trip exactly.
O(number of bones).
"""

from __future__ import annotations

from pathlib import Path

from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = ["format_asf", "write_asf"]


def _num(x: float) -> str:
    return repr(float(x))


def format_asf(skeleton: Skeleton) -> str:
    """ASF text for ``skeleton`` (LF line endings; numbers round-trip exactly)."""
    s = skeleton
    out = [
        "# ASF written by rgp_zoo",
        f":version {s.version}",
        f":name {s.name}",
        ":units",
        f"  mass {_num(s.units['mass'])}",
        f"  length {_num(s.units['length'])}",
        f"  angle {s.units['angle']}",
    ]
    if s.documentation:
        out.append(":documentation")
        out.extend(f"  {d}" for d in s.documentation)
    r = s.root
    out += [
        ":root",
        f"  order {' '.join(r.order)}",
        f"  axis {r.axis}",
        f"  position {' '.join(map(_num, r.position))}",
        f"  orientation {' '.join(map(_num, r.orientation))}",
        ":bonedata",
    ]
    for b in s.bones:
        out += [
            "  begin",
            f"    id {b.id}",
            f"    name {b.name}",
            f"    direction {' '.join(map(_num, b.direction))}",
            f"    length {_num(b.length)}",
            f"    axis {' '.join(map(_num, b.axis))} {b.axis_order}",
        ]
        if b.dof:
            out.append(f"    dof {' '.join(b.dof)}")
        if b.limits:
            pairs = [f"({_num(lo)} {_num(hi)})" for lo, hi in b.limits]
            out.append(f"    limits {pairs[0]}")
            out.extend(f"           {p}" for p in pairs[1:])
        out.append("  end")
    out += [":hierarchy", "  begin"]
    out += [f"    {p} {' '.join(cs)}" for p, cs in s.hierarchy.items()]
    out += ["  end", ""]
    return "\n".join(out)


def write_asf(path: str | Path, skeleton: Skeleton) -> None:
    """Write ``skeleton`` as an ASF file (see :func:`format_asf`)."""
    Path(path).write_text(format_asf(skeleton), encoding="ascii", newline="\n")
