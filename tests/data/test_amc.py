import time

import numpy as np
import pytest

from rgp_zoo.data.mocap import (
    CMU_AMC_BONE_ORDER,
    CMU_SKELETON_BONE_ORDER,
    MocapFormatError,
    amc_to_skeleton_order,
    format_amc,
    parse_amc,
    read_amc,
    read_asf,
    sample_every,
    skeleton_to_amc_order,
    write_amc,
)

# AMC trials per subject folder in the shared data (MANIFEST.md); other subjects
# may sit beside them and are round-tripped too
AMC_TRIALS = {"subject35": 21, "subject02": 1, "subject09": 1, "subject64": 10,
              "subject118": 30}


def _amc_files(data_dir):
    return sorted((data_dir / "cmu").glob("subject*/*.amc"))


@pytest.mark.timeout(120)
def test_round_trip_every_shared_amc(data_dir, tmp_path):
    files = _amc_files(data_dir)
    for folder, count in AMC_TRIALS.items():
        here = [f for f in files if f.parent.name == folder]
        assert len(here) >= count, f"{folder}: {len(here)} AMC files, expected {count}"
    skels = {}
    for f in files:
        subj = f.parent.name.removeprefix("subject")
        skel = skels.setdefault(subj, read_asf(f.parent / f"{subj}.asf"))
        m = read_amc(f, skel)
        assert m.values.shape[1] == 62 and m.bone_order == CMU_AMC_BONE_ORDER
        out = tmp_path / f.name
        write_amc(out, m, newline="\r\n")
        back = read_amc(out, skel)
        np.testing.assert_array_equal(back.values, m.values)
        assert back.channel_names == m.channel_names


def test_frame_count_and_rate(data_dir, skel35):
    m = read_amc(data_dir / "cmu" / "subject35" / "35_01.amc", skel35)
    assert m.T == 358 and m.frame_rate == 120.0 and m.name == "35_01"
    assert m.values[0, :6].tolist() == [
        4.40047,
        17.8934,
        -21.0986,
        -0.943965,
        -8.37963,
        -7.42612,
    ]
    assert m.comments[0].startswith("#!OML:ASF")
    s = sample_every(m, 4)
    assert s.T == 90 and s.frame_rate == 30.0
    np.testing.assert_array_equal(s.values, m.values[::4])


@pytest.mark.timeout(60)
def test_parse_subject_118(data_dir):
    # every file of the largest subject parses (its speed is measured in
    # benchmarks, not asserted here: absolute times move with the machine's load)
    folder = data_dir / "cmu" / "subject118"
    t0 = time.perf_counter()
    skel = read_asf(folder / "118.asf")
    motions = [read_amc(p, skel) for p in sorted(folder.glob("118_*.amc"))]
    elapsed = time.perf_counter() - t0
    frames = sum(m.T for m in motions)
    print(
        f"\nparsed subject 118: {len(motions)} files, {frames} frames "
        f"in {elapsed:.2f} s"
    )
    assert len(motions) == 30 and frames > 19000


def test_channel_orders_both_ways(skel35, tiny_skeleton):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(7, 62))
    s = amc_to_skeleton_order(v, skel35)
    np.testing.assert_array_equal(skeleton_to_amc_order(s, skel35), v)
    names_amc = skel35.channel_names(CMU_AMC_BONE_ORDER)
    names_skel = skel35.channel_names()
    assert [names_amc.index(n) for n in names_skel] == [
        int(np.flatnonzero(v[0] == x)[0]) for x in s[0]
    ]
    assert skel35.channel_names(CMU_SKELETON_BONE_ORDER) == names_skel


def test_motion_reorder(tiny_motion, tiny_skeleton):
    m = tiny_motion.in_skeleton_order()
    assert m.bone_order == ("root", "thigh", "shin", "spine")
    back = m.reorder(tiny_motion.bone_order)
    np.testing.assert_array_equal(back.values, tiny_motion.values)
    with pytest.raises(ValueError, match="permutation"):
        m.reorder(("root", "thigh"))


def test_crlf_lf_and_without_skeleton(tiny_motion, tiny_skeleton):
    text = format_amc(tiny_motion)
    a = parse_amc(text, tiny_skeleton)
    b = parse_amc(text.replace("\n", "\r\n"), tiny_skeleton)
    c = parse_amc(text)  # layout from frame 1
    np.testing.assert_array_equal(a.values, tiny_motion.values)
    np.testing.assert_array_equal(b.values, a.values)
    np.testing.assert_array_equal(c.values, a.values)
    assert a.channel_names[:2] == ("root.tx", "root.ty")
    assert c.channel_names[6] == "spine.0"


def test_precision_writes_rounded(tiny_motion, tiny_skeleton):
    m = parse_amc(format_amc(tiny_motion, precision=3), tiny_skeleton)
    np.testing.assert_allclose(m.values, tiny_motion.values, rtol=5e-3)


def test_bones_in_another_order_in_a_later_frame(tiny_motion, tiny_skeleton):
    lines = format_amc(tiny_motion).splitlines()
    i = lines.index("2")
    lines[i + 1], lines[i + 2] = lines[i + 2], lines[i + 1]
    m = parse_amc("\n".join(lines), tiny_skeleton)
    np.testing.assert_array_equal(m.values, tiny_motion.values)


def test_limits_are_not_enforced(tiny_motion, tiny_skeleton):
    v = tiny_motion.values.copy()
    v[:, -1] = 500.0  # spine.rz limit is (-30, 30)
    m = parse_amc(format_amc(type(tiny_motion)(v, tiny_motion.bones)), tiny_skeleton)
    assert (m.values[:, -1] == 500.0).all()


# -- bad input -------------------------------------------------------------------
def _lines(motion):
    return format_amc(motion).splitlines()


def _bad(text, match, skeleton=None, **kw):
    with pytest.raises(MocapFormatError, match=match) as e:
        parse_amc(text, skeleton, source="bad.amc", **kw)
    return e.value


def test_missing_fully_specified(tiny_motion):
    text = format_amc(tiny_motion).replace(":FULLY-SPECIFIED\n", "")
    _bad(text, r"bad\.amc:\d+: missing ':FULLY-SPECIFIED'")


def test_missing_degrees(tiny_motion):
    text = format_amc(tiny_motion).replace(":DEGREES\n", "")
    _bad(text, r"bad\.amc:\d+: missing ':DEGREES'")


def test_bone_not_in_skeleton(tiny_motion, tiny_skeleton):
    text = format_amc(tiny_motion).replace("\nshin ", "\nknee ", 1)
    err = _bad(text, r"bad\.amc:\d+: bone 'knee' is not in the skeleton", tiny_skeleton)
    assert text.splitlines()[err.line - 1].startswith("knee")


def test_bone_not_in_frame_1_without_skeleton(tiny_motion):
    lines = _lines(tiny_motion)
    j = lines.index("3") + 1
    lines[j] = "knee 1 2 3"
    _bad("\n".join(lines), rf"bad\.amc:{j + 1}: bone 'knee' is not in frame 1")


def test_wrong_number_of_values(tiny_motion, tiny_skeleton):
    lines = _lines(tiny_motion)
    j = lines.index("2") + 3  # the thigh line of frame 2
    lines[j] += " 1.0"
    text = "\n".join(lines)
    _bad(
        text,
        rf"bad\.amc:{j + 1}: bone 'thigh' needs 3 value\(s\), got 4",
        tiny_skeleton,
    )
    _bad(text, rf"bad\.amc:{j + 1}: bone 'thigh' needs 3 value\(s\), got 4")


def test_non_numeric_value(tiny_motion, tiny_skeleton):
    lines = _lines(tiny_motion)
    j = lines.index("4") + 2
    parts = lines[j].split()
    lines[j] = " ".join([parts[0], "abc", *parts[2:]])
    _bad("\n".join(lines), rf"bad\.amc:{j + 1}: non-numeric value 'abc'", tiny_skeleton)


def test_nan_value(tiny_motion, tiny_skeleton):
    lines = _lines(tiny_motion)
    j = lines.index("4") + 2
    parts = lines[j].split()
    lines[j] = " ".join([parts[0], "nan", *parts[2:]])
    _bad("\n".join(lines), rf"bad\.amc:{j + 1}: non-finite value 'nan'", tiny_skeleton)


def test_frame_out_of_order(tiny_motion):
    lines = _lines(tiny_motion)
    j = lines.index("3")
    lines[j] = "2"
    _bad(
        "\n".join(lines),
        rf"bad\.amc:{j + 1}: frame 2 out of order \(expected frame 3\)",
    )


def test_frame_missing(tiny_motion):
    lines = _lines(tiny_motion)
    j = lines.index("3")
    del lines[j : j + 5]  # frame 3 and its 4 bone lines
    _bad("\n".join(lines), rf"bad\.amc:{j + 1}: frame\(s\) 3 missing \(found frame 4")


def test_frame_lacks_a_bone(tiny_motion):
    lines = _lines(tiny_motion)
    j = lines.index("3")
    del lines[j + 2]
    _bad("\n".join(lines), rf"bad\.amc:{j + 1}: frame 3 lacks bone\(s\) spine")


def test_duplicate_bone_in_frame(tiny_motion):
    lines = _lines(tiny_motion)
    j = lines.index("2")
    lines.insert(j + 2, lines[j + 1])
    _bad("\n".join(lines), rf"bad\.amc:{j + 3}: bone 'root' appears twice in frame 2")


@pytest.mark.parametrize("cut", ["lines", "values"])
def test_truncated_last_frame(tiny_motion, tiny_skeleton, cut, tmp_path):
    lines = _lines(tiny_motion)
    j = lines.index("5")
    if cut == "lines":
        lines = lines[: j + 3]
    else:
        lines = lines[: j + 4]
        lines[-1] = " ".join(lines[-1].split()[:2])
    text = "\n".join(lines)
    _bad(
        text,
        rf"bad\.amc:{j + 1}: the last frame \(5\) is truncated; pass "
        r"drop_truncated=True",
        tiny_skeleton,
    )
    p = tmp_path / "t.amc"
    p.write_text(text)
    m = read_amc(p, tiny_skeleton, drop_truncated=True)
    assert m.T == 4
    np.testing.assert_array_equal(m.values, tiny_motion.values[:4])


def test_empty_file(tmp_path):
    p = tmp_path / "e.amc"
    p.write_bytes(b"")
    with pytest.raises(MocapFormatError, match=r"e\.amc: empty file"):
        read_amc(p)
    with pytest.raises(MocapFormatError, match=r"empty file"):
        parse_amc("  \n\n")


def test_binary_garbage(tmp_path):
    p = tmp_path / "g.amc"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(MocapFormatError, match=r"g\.amc:1: binary data"):
        read_amc(p)
    p.write_bytes(b":FULLY-SPECIFIED\n:DEGREES\n1\nroot \xff\xfe\n")
    with pytest.raises(MocapFormatError, match=r"g\.amc:4: binary data .* not UTF-8"):
        read_amc(p)


def test_header_only(tiny_motion):
    _bad(":FULLY-SPECIFIED\n:DEGREES\n", r"no frames")


def test_bone_line_before_first_frame(tiny_motion):
    _bad(
        ":FULLY-SPECIFIED\n:DEGREES\nroot 1 2 3 4 5 6\n1\n",
        r"bad\.amc:3: bone line 'root' before",
    )


# -- parser edges (issue 25, item 7) ------------------------------------------------
@pytest.mark.parametrize(
    ("tok", "match"),
    [
        ("1_000", r"digit-group underscore in value '1_000'"),
        ("-2_5.5", r"digit-group underscore in value '-2_5\.5'"),
        ("inf", r"non-finite value 'inf'"),
        ("-Infinity", r"non-finite value '-Infinity'"),
        ("1e999", r"non-finite value '1e999' \(overflows to infinity\)"),
        ("\u0663", r"non-numeric value '\u0663'"),  # ARABIC-INDIC DIGIT THREE
        ("\uff11.5", r"non-numeric value '\uff11\.5'"),  # FULLWIDTH DIGIT ONE
    ],
)
@pytest.mark.parametrize("with_skeleton", [True, False])
def test_values_must_be_plain_finite_decimals(
    tiny_motion, tiny_skeleton, tok, match, with_skeleton
):
    lines = _lines(tiny_motion)
    j = lines.index("4") + 3  # the thigh line of frame 4
    parts = lines[j].split()
    lines[j] = " ".join([parts[0], parts[1], tok, *parts[3:]])
    _bad(
        "\n".join(lines),
        rf"bad\.amc:{j + 1}: {match} for bone 'thigh'",
        tiny_skeleton if with_skeleton else None,
    )


def test_plain_decimal_forms_are_accepted(tiny_skeleton):
    text = (
        ":FULLY-SPECIFIED\n:DEGREES\n1\nroot +1 -2. .5 1e2 -1E-2 +0.0\n"
        "spine 3 4\nthigh 5 6 7\nshin 8\n"
    )
    m = parse_amc(text, tiny_skeleton)
    np.testing.assert_array_equal(m.values[0, :6], [1, -2, 0.5, 100, -0.01, 0])


def test_utf8_byte_order_mark_is_ignored(tiny_motion, tiny_skeleton, tmp_path):
    text = format_amc(tiny_motion)
    m = parse_amc("\ufeff" + text, tiny_skeleton)
    np.testing.assert_array_equal(m.values, tiny_motion.values)
    p = tmp_path / "bom.amc"
    p.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    np.testing.assert_array_equal(read_amc(p, tiny_skeleton).values, tiny_motion.values)
    p.write_bytes(b"\xef\xbb\xbf\r\n")
    with pytest.raises(MocapFormatError, match=r"bom\.amc: empty file"):
        read_amc(p)
