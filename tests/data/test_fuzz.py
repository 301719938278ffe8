"""Mutated ASF/AMC text: the parsers raise MocapFormatError and nothing else.

600 mutated AMC files + 600 mutated ASF files + 300 random byte strings per run
(seeded: derandomize=True, no example database); whatever parses holds only
finite numbers. Then the parser edges of issue 25: a digit-group underscore put
into any number is reported at its line, a byte-order mark or CRLF changes
nothing, and random trees up to 3000 bones deep parse without recursion.
"""

import re
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rgp_zoo.data.mocap import (
    Bone,
    MocapFormatError,
    Motion,
    Root,
    Skeleton,
    format_amc,
    format_asf,
    parse_amc,
    parse_asf,
)
from rgp_zoo.data.mocap.textio import decode_text

_SETTINGS = settings(
    max_examples=600,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
_JUNK = st.sampled_from(
    [
        "",
        " ",
        "\n",
        "\r\n",
        "x",
        "-",
        ".",
        "1",
        "nan",
        "1e999",
        ":",
        "#",
        "(",
        ")",
        "begin",
        "end",
        "root",
        "thigh",
        ":FULLY-SPECIFIED",
        ":DEGREES",
        "²",
        "\x00",
        "dof rx",
        "limits (1 2)",
        ":hierarchy",
        "3 4",
        "\t",
        "1_000",
        "2_5.5",
        "1e5_0",
        "_",
        "inf",
        "-Infinity",
        "\u0663",
        "\uff11",
        "\ufeff",
    ]
)


def _mutate(text: str, ops: list[tuple[int, int, int, str]]) -> str:
    for kind, a, b, junk in ops:
        n = max(len(text), 1)
        i, j = a % n, (a + b % 40) % n
        if kind == 0:  # delete a span
            text = text[:i] + text[j:]
        elif kind == 1:  # insert junk
            text = text[:i] + junk + text[i:]
        elif kind == 2:  # replace a span with junk
            text = text[:i] + junk + text[j:]
        elif kind == 3:  # duplicate a span
            text = text[:j] + text[i:j] + text[j:]
        else:  # truncate
            text = text[:i]
    return text


_OPS = st.lists(
    st.tuples(st.integers(0, 4), st.integers(0, 10_000), st.integers(0, 10_000), _JUNK),
    min_size=1,
    max_size=4,
)


def _finite(result):
    """What a parser returns holds no NaN/inf (ASF limits may be ±inf, not NaN)."""
    if isinstance(result, Motion):
        assert np.isfinite(result.values).all()
    elif isinstance(result, Skeleton):
        assert sorted(result.joint_names) == sorted(
            ["root", *(b.name for b in result.bones)]
        )
        for b in result.bones:
            assert np.isfinite([b.length, *b.direction, *b.axis]).all()
            assert not np.isnan(np.asarray(b.limits, dtype=float)).any()


def _check(fn, *args, **kw):
    try:
        result = fn(*args, **kw)
    except MocapFormatError:
        return
    _finite(result)


@pytest.mark.timeout(120)
@_SETTINGS
@given(ops=_OPS, use_skeleton=st.booleans(), drop=st.booleans())
def test_fuzz_amc(tiny_skeleton, tiny_motion_factory, ops, use_skeleton, drop):
    text = format_amc(tiny_motion_factory(tiny_skeleton, n_frames=3, seed=0))
    _check(
        parse_amc,
        _mutate(text, ops),
        tiny_skeleton if use_skeleton else None,
        drop_truncated=drop,
    )


@pytest.mark.timeout(120)
@_SETTINGS
@given(ops=_OPS)
def test_fuzz_asf(tiny_skeleton, ops):
    _check(parse_asf, _mutate(format_asf(tiny_skeleton), ops))


@pytest.mark.timeout(60)
@settings(max_examples=300, derandomize=True, deadline=None, database=None)
@given(data=st.binary(max_size=300))
def test_fuzz_bytes(data):
    try:
        text = decode_text(data)
    except MocapFormatError:
        return
    _check(parse_amc, text)
    _check(parse_asf, text)


# -- parser edges (issue 25, item 7) ------------------------------------------------
_EDGE = settings(
    max_examples=150,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
# numbers with two adjacent digits, so that float() accepts an underscore between them
_NUMBER = re.compile(r"(?<![\w.])[+-]?[0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?(?![\w.])")


def _put_underscore(text, k, i, skip=()):
    """Put '_' between two digits of the k-th number; return (text, its line)."""
    cands = []
    for m in _NUMBER.finditer(text):
        line_start = text.rfind("\n", 0, m.start()) + 1
        if text[line_start:].lstrip().startswith(skip):
            continue
        tok = m.group()
        spots = [j for j in range(1, len(tok)) if tok[j - 1 : j + 1].isdigit()]
        if spots:
            cands.append((m.start(), spots))
    assert cands
    start, spots = cands[k % len(cands)]
    at = start + spots[i % len(spots)]
    return text[:at] + "_" + text[at:], text.count("\n", 0, at) + 1


@pytest.mark.timeout(60)
@_EDGE
@given(k=st.integers(0, 10_000), i=st.integers(0, 20), use_skeleton=st.booleans())
def test_fuzz_underscore_in_an_amc_value(
    tiny_skeleton, tiny_motion_factory, k, i, use_skeleton
):
    motion = tiny_motion_factory(tiny_skeleton, n_frames=3, seed=1)
    motion = Motion(motion.values * 100, motion.bones)  # values with more digits
    bad, line = _put_underscore(format_amc(motion), k, i)
    with pytest.raises(MocapFormatError, match="digit-group underscore") as e:
        parse_amc(bad, tiny_skeleton if use_skeleton else None, source="f.amc")
    assert e.value.line == line


@pytest.mark.timeout(60)
@_EDGE
@given(k=st.integers(0, 10_000), i=st.integers(0, 20))
def test_fuzz_underscore_in_an_asf_number(tiny_skeleton, k, i):
    # ids are integers with their own check; the version is free text
    bad, line = _put_underscore(format_asf(tiny_skeleton), k, i, skip=(":version",))
    with pytest.raises(MocapFormatError) as e:
        parse_asf(bad, source="f.asf")
    assert e.value.line == line
    assert "underscore" in e.value.reason or "id must be" in e.value.reason


@pytest.mark.timeout(60)
@_EDGE
@given(bom=st.booleans(), crlf=st.booleans(), seed=st.integers(0, 1000))
def test_fuzz_byte_order_mark_and_line_endings_change_nothing(
    tiny_skeleton, tiny_motion_factory, bom, crlf, seed
):
    motion = tiny_motion_factory(tiny_skeleton, n_frames=3, seed=seed)
    for text, parse, check in (
        (format_amc(motion), lambda t: parse_amc(t, tiny_skeleton), "values"),
        (format_asf(tiny_skeleton), parse_asf, "joint_names"),
    ):
        want = getattr(parse(text), check)
        raw = (text.replace("\n", "\r\n") if crlf else text).encode()
        raw = b"\xef\xbb\xbf" + raw if bom else raw
        got = getattr(parse(decode_text(raw)), check)
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
        if bom:
            np.testing.assert_array_equal(
                np.asarray(getattr(parse("\ufeff" + text), check)), np.asarray(want)
            )


def _random_tree(n, seed, branch):
    """n bones: a chain (deep) that branches off an earlier bone with prob. branch."""
    rng = np.random.default_rng(seed)
    parent = ["root"]
    for i in range(1, n):
        jump = rng.random() < branch
        parent.append(f"b{rng.integers(i)}" if jump else f"b{i - 1}")
    hierarchy = {}
    for i, p in enumerate(parent):
        hierarchy[p] = (*hierarchy.get(p, ()), f"b{i}")
    bones = tuple(
        Bone(i + 1, f"b{i}", rng.normal(size=3), float(rng.random()), np.zeros(3))
        for i in range(n)
    )
    return bones, hierarchy


def _recursive_order(hierarchy):
    """Reference depth-first order (recursion, with the limit raised for the test)."""
    out = []

    def visit(name):
        out.append(name)
        for c in hierarchy.get(name, ()):
            visit(c)

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10_000))
    try:
        visit("root")
    finally:
        sys.setrecursionlimit(limit)
    return tuple(out)


@pytest.mark.timeout(60)
@settings(max_examples=8, derandomize=True, deadline=None, database=None)
@given(n=st.integers(1, 3000), seed=st.integers(0, 2**32 - 1), branch=st.floats(0, 0.5))
@example(n=3000, seed=0, branch=0.0)  # a chain deeper than even hypothesis allows
def test_fuzz_deep_random_trees(n, seed, branch):
    bones, hierarchy = _random_tree(n, seed, branch)
    units = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    skel = parse_asf(format_asf(Skeleton("t", units, Root(), bones, hierarchy)))
    assert skel.joint_names == _recursive_order(hierarchy)
    assert all(p < j for j, p in enumerate(skel.parent_index))
