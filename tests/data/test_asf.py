import numpy as np
import pytest

from rgp_zoo.data.mocap import (
    CMU_SKELETON_BONE_ORDER,
    Bone,
    MocapFormatError,
    Root,
    Skeleton,
    format_asf,
    forward_kinematics,
    parse_asf,
    read_asf,
    write_asf,
)


@pytest.mark.parametrize("subject", [35, 64, 118])
def test_real_asf_parses(data_dir, subject):
    s = read_asf(data_dir / "cmu" / f"subject{subject}" / f"{subject}.asf")
    assert s.units == {"mass": 1.0, "length": 0.45, "angle": "deg"}
    assert s.root.order == ("TX", "TY", "TZ", "RX", "RY", "RZ")
    assert s.root.axis == "XYZ"
    assert len(s.bones) == 30 and len(s.joint_names) == 31
    assert s.n_channels == 62
    assert s.depth_first_bones == CMU_SKELETON_BONE_ORDER
    femur = s.bone("lfemur")
    assert femur.dof == ("rx", "ry", "rz") and femur.axis_order == "XYZ"
    assert femur.limits == ((-160.0, 20.0), (-70.0, 70.0), (-60.0, 70.0))
    assert s.bone("lhipjoint").dof == () and s.bone("lhipjoint").limits == ()
    assert s.hierarchy["thorax"] == ("lowerneck", "lclavicle", "rclavicle")
    assert s.channel_names()[:7] == (
        "root.tx",
        "root.ty",
        "root.tz",
        "root.rx",
        "root.ry",
        "root.rz",
        "lfemur.rx",
    )


def test_asf_values_of_35(skel35):
    b = skel35.bone("lfoot")
    np.testing.assert_array_equal(b.direction, [0.0786834, -0.216181, 0.973178])
    assert b.length == 2.28657
    np.testing.assert_array_equal(b.axis, [-90, 7.62852e-016, 20])
    assert b.dof == ("rx", "rz") and b.id == 4


def test_write_read_round_trip(skel35, tmp_path):
    path = tmp_path / "35.asf"
    write_asf(path, skel35)
    s = read_asf(path)
    assert s.joint_names == skel35.joint_names
    assert s.hierarchy == skel35.hierarchy
    for a, b in zip(s.bones, skel35.bones, strict=True):
        assert (a.name, a.dof, a.limits, a.length, a.axis_order) == (
            b.name,
            b.dof,
            b.limits,
            b.length,
            b.axis_order,
        )
        np.testing.assert_array_equal(a.direction, b.direction)
        np.testing.assert_array_equal(a.axis, b.axis)


def test_crlf_and_lf(tiny_skeleton):
    text = format_asf(tiny_skeleton)
    a = parse_asf(text)
    b = parse_asf(text.replace("\n", "\r\n"))
    assert a.joint_names == b.joint_names == ("root", "hip", "thigh", "shin", "spine")


# -- bad input -------------------------------------------------------------------
def _bad(text, match):
    with pytest.raises(MocapFormatError, match=match) as e:
        parse_asf(text, source="bad.asf")
    assert str(e.value).startswith("bad.asf")
    return e.value


def test_unknown_bone_in_hierarchy(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace("thigh shin", "thigh knee")
    err = _bad(text, r"bad\.asf:\d+: hierarchy refers to unknown bone 'knee'")
    assert text.splitlines()[err.line - 1].strip() == "thigh knee"


def test_hierarchy_cycle(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace(
        "    hip thigh\n", "    hip thigh\n    shin hip\n"
    )
    text = text.replace("root hip spine", "root spine")
    _bad(text, r"bad\.asf:\d+: .*cycle")


def test_hierarchy_two_parents(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace("thigh shin", "thigh shin spine")
    _bad(text, r"bad\.asf:\d+: bone 'spine' has two parents")


def test_bone_not_attached(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace("    thigh shin\n", "")
    _bad(text, r"bone 'shin' is not connected to the root")


def test_non_numeric_direction(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace(
        "direction 0.0 -1.0 0.0", "direction 0.0 x 0.0", 1
    )
    _bad(text, r"bad\.asf:\d+: direction has a non-numeric value")


def test_limits_count(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace(
        "limits (-10.0 170.0)", "limits (-10.0 170.0) (1 2)"
    )
    _bad(text, r"bone 'shin' has 1 dof but 2 limits")


def test_empty_and_binary(tmp_path):
    with pytest.raises(MocapFormatError, match=r"empty"):
        parse_asf("", source="e.asf")
    p = tmp_path / "g.asf"
    p.write_bytes(b":version 1\n\x00\xff\xfe garbage")
    with pytest.raises(MocapFormatError, match=r"g\.asf:2: binary data"):
        read_asf(p)


def test_missing_sections(tiny_skeleton):
    text = format_asf(tiny_skeleton)
    _bad(text.split(":hierarchy")[0], r"missing :hierarchy")


# -- parser edges (issue 25, item 7) ------------------------------------------------
def _chain(n, dof=("rx",)):
    """root -> b0 -> b1 -> … -> b{n-1}: each bone one unit up, ``dof`` each."""
    bones = tuple(
        Bone(i + 1, f"b{i}", np.array([0.0, 1.0, 0.0]), 1.0, np.zeros(3), "XYZ", dof)
        for i in range(n)
    )
    hierarchy = {"root": ("b0",), **{f"b{i}": (f"b{i + 1}",) for i in range(n - 1)}}
    return bones, hierarchy


@pytest.mark.timeout(30)
def test_a_chain_deeper_than_the_recursion_limit(tmp_path):
    n = 1200  # > sys.getrecursionlimit() (1000): the old recursive walk overflowed
    bones, hierarchy = _chain(n)
    skel = Skeleton(
        "deep", {"mass": 1.0, "length": 1.0, "angle": "deg"}, Root(), bones, hierarchy
    )
    assert skel.joint_names == ("root", *(f"b{i}" for i in range(n)))
    path = tmp_path / "deep.asf"
    write_asf(path, skel)
    back = read_asf(path)
    assert back.joint_names == skel.joint_names
    np.testing.assert_array_equal(back.parent_index, np.arange(-1, n))
    values = np.zeros(back.n_channels)
    values[6] = 90.0  # b0 turns about x: the whole chain lies along +z
    x = forward_kinematics(back, values)
    np.testing.assert_allclose(x[-1], [0.0, 0.0, float(n)], atol=1e-9)


def test_a_deep_detached_piece_or_cycle_is_an_error_not_a_crash(tiny_skeleton):
    bones, hierarchy = _chain(1500)
    skel = Skeleton(
        "deep", {"mass": 1.0, "length": 1.0, "angle": "deg"}, Root(), bones, hierarchy
    )
    text = format_asf(skel)
    _bad(text.replace("    root b0\n", ""), r"bone 'b0' is not connected to the root")
    looped = text.replace("    root b0\n", "    root\n    b1499 b0\n")
    _bad(looped, r"bad\.asf:\d+: the hierarchy has a cycle through bone 'b0'")


def test_skeleton_built_by_hand_must_be_a_tree(tiny_skeleton):
    s = tiny_skeleton
    with pytest.raises(ValueError, match=r"bone 'shin' is reached twice"):
        Skeleton(s.name, s.units, s.root, s.bones, {**s.hierarchy, "spine": ("shin",)})
    with pytest.raises(ValueError, match=r"reached twice"):  # a cycle under root
        Skeleton(s.name, s.units, s.root, s.bones, {**s.hierarchy, "shin": ("hip",)})


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (
            "length 4.0",
            "length 4_000.0",
            r"length has a digit-group underscore in value '4_000\.0'",
        ),
        (
            "direction 0.0 1.0 0.0",
            "direction 0.0 1_0.0 0.0",
            r"direction has a digit-group underscore in value '1_0\.0'",
        ),
        (
            "length 0.45",
            "length 0_45",
            r"units length has a digit-group underscore in value '0_45'",
        ),
        (
            "(-10.0 170.0)",
            "(-10.0 1_70.0)",
            r"limit \(-10\.0 1_70\.0\) has a digit-group underscore",
        ),
        ("length 4.0", "length nan", r"length has a non-finite value 'nan'"),
        ("length 4.0", "length inf", r"length has a non-finite value 'inf'"),
        ("length 4.0", "length 1e999", r"length has a non-finite value '1e999'"),
        (
            "length 4.0",
            "length -Infinity",
            r"length has a non-finite value '-Infinity'",
        ),
        (
            "length 4.0",
            "length \uff14.0",
            r"length has a non-numeric value '\uff14\.0'",
        ),
        ("(-10.0 170.0)", "(nan 170.0)", r"limit \(nan 170\.0\) has a non-finite"),
    ],
)
def test_numbers_must_be_plain_finite_decimals(tiny_skeleton, old, new, match):
    text = format_asf(tiny_skeleton)
    assert old in text
    bad = text.replace(old, new, 1)
    err = _bad(bad, rf"bad\.asf:\d+: {match}")
    assert new.split()[-1].strip("()") in bad.splitlines()[err.line - 1]


def test_infinite_limits_mean_no_limit(tiny_skeleton):
    text = format_asf(tiny_skeleton).replace("(-10.0 170.0)", "(-inf inf)")
    assert parse_asf(text).bone("shin").limits == ((-np.inf, np.inf),)


def test_utf8_byte_order_mark_is_ignored(tiny_skeleton, tmp_path):
    text = format_asf(tiny_skeleton)
    want = parse_asf(text)
    assert parse_asf("\ufeff" + text).joint_names == want.joint_names
    p = tmp_path / "bom.asf"
    p.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    got = read_asf(p)
    assert got.joint_names == want.joint_names and got.name == want.name


def test_utf16_is_named(tiny_skeleton, tmp_path):
    p = tmp_path / "u16.asf"
    p.write_bytes(format_asf(tiny_skeleton).encode("utf-16"))
    with pytest.raises(MocapFormatError, match=r"u16\.asf:1: UTF-16/UTF-32 byte-order"):
        read_asf(p)
