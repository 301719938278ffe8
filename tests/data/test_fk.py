import numpy as np
import pytest

from rgp_zoo.data.mocap import (
    bone_lengths,
    euler_matrices,
    read_amc,
    read_asf,
    sample_every,
)
from rgp_zoo.data.mocap.plausibility import (
    CONTACT_HEIGHT_CM,
    CONTACT_SPEED_CM_S,
    bone_length_error,
    foot_contact,
    foot_skate,
)

WALK_TRIALS = range(1, 9)


def _fk(data_dir, subject, trial, every=1):
    folder = data_dir / "cmu" / f"subject{subject}"
    skel = read_asf(folder / f"{subject}.asf")
    m = sample_every(read_amc(folder / f"{subject}_{trial:02d}.amc", skel), every)
    return skel, m, skel.forward_kinematics(m.values, bone_order=m.bone_order)


def test_euler_order_convention():
    a = np.deg2rad([[30.0, 0.0, 90.0]])
    r = euler_matrices(a, "xyz")[0]
    rx = euler_matrices(a[:, :1], "x")[0]
    rz = euler_matrices(a[:, 2:], "z")[0]
    np.testing.assert_allclose(r, rz @ rx, atol=1e-15)  # x applied first
    np.testing.assert_allclose(rz @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)


def test_rest_pose_matches_asf_directions(skel35):
    pos = skel35.forward_kinematics(np.zeros(62))
    names = skel35.joint_names
    for j, name in enumerate(names[1:], start=1):
        parent = skel35.parent_index[j]
        np.testing.assert_allclose(
            pos[j] - pos[parent], skel35.bone(name).offset, atol=1e-12
        )


def test_tiny_skeleton_known_answer(tiny_skeleton):
    # thigh rx = 90 degrees about the thigh's local x axis, which the ASF "axis 0 0 20"
    # turns 20 degrees about world z: C M C^-1 is a rotation by 90 degrees about
    # k = (cos 20, sin 20, 0). Independent reference: Rodrigues' formula.
    v = np.zeros(tiny_skeleton.n_channels)
    v[tiny_skeleton.channel_names().index("thigh.rx")] = 90.0
    pos = tiny_skeleton.forward_kinematics(v)
    j = tiny_skeleton.joint_names
    seg = pos[j.index("thigh")] - pos[j.index("hip")]
    c = np.deg2rad(20.0)
    k = np.array([np.cos(c), np.sin(c), 0.0])
    rest = np.array([0.0, -4.0, 0.0])
    expected = np.cross(k, rest) + k * (k @ rest)  # theta = 90 degrees
    np.testing.assert_allclose(seg, expected, atol=1e-12)
    np.testing.assert_allclose(
        pos[j.index("shin")] - pos[j.index("thigh")], expected, atol=1e-12
    )  # the child follows


@pytest.mark.parametrize("subject,trial", [(35, 1), (64, 1), (118, 1)])
def test_bone_lengths_constant(data_dir, subject, trial):
    skel, _, pos = _fk(data_dir, subject, trial)
    lengths = bone_lengths(skel, pos)
    assert np.abs(lengths - lengths[0]).max() < 1e-9
    rest = np.array([np.linalg.norm(skel.bone(n).offset) for n in skel.joint_names[1:]])
    np.testing.assert_allclose(lengths[0], rest, atol=1e-9)
    assert bone_length_error(pos, skel) < 1e-9


@pytest.mark.parametrize(
    "subject,trial", [(35, 1), (35, 5), (64, 1), (64, 10), (118, 1)]
)
def test_upright_and_human_sized(data_dir, subject, trial):
    skel, _, pos = _fk(data_dir, subject, trial, every=4)
    cm = pos * skel.cm_per_unit
    j = skel.joint_names
    head, root = cm[:, j.index("head"), 1], cm[:, j.index("root"), 1]
    feet = cm[
        :, [j.index("lfoot"), j.index("rfoot"), j.index("ltoes"), j.index("rtoes")], 1
    ]
    assert (head > root).mean() > 0.95  # Y up, not upside down
    assert (root > feet.max(axis=1)).mean() > 0.95
    standing = np.median(head - feet.min(axis=1))
    assert 140 < standing < 200  # cm: a person


def test_feet_alternate_while_walking(data_dir):
    for trial in WALK_TRIALS:
        skel, m, pos = _fk(data_dir, 35, trial, every=4)
        c = foot_contact(pos, skel, m.frame_rate)
        frac = c.mean(axis=0)
        assert ((frac > 0.3) & (frac < 0.95)).all(), (trial, frac)
        # each foot lifts off and lands at least once in a 3-4 s walk
        assert ((np.diff(c.astype(int), axis=0) != 0).sum(axis=0) >= 2).all()
        assert (~c.any(axis=1)).mean() < 0.1  # neither foot down: rare


def test_wrong_euler_order_is_caught(data_dir, skel35):
    """With the inverse composition (x last) the neither-foot frames become common."""
    import rgp_zoo.data.mocap.kinematics as k

    skel, m, pos = _fk(data_dir, 35, 1, every=4)
    good = (~foot_contact(pos, skel, m.frame_rate).any(axis=1)).mean()
    original = k.euler_matrices
    try:
        k.euler_matrices = lambda a, order: original(a[:, ::-1], order[::-1])
        bad_pos = skel.forward_kinematics(m.values, bone_order=m.bone_order)
    finally:
        k.euler_matrices = original
    bad = (~foot_contact(bad_pos, skel, m.frame_rate).any(axis=1)).mean()
    assert bad > good + 0.1


def test_foot_skate_of_real_walking(data_dir):
    values = {}
    for trial in WALK_TRIALS:
        skel, m, pos = _fk(data_dir, 35, trial, every=4)
        values[trial] = foot_skate(pos, skel, m.frame_rate)
    print(
        f"\nfoot skate, 30 Hz, height <= {CONTACT_HEIGHT_CM} cm, speed < "
        f"{CONTACT_SPEED_CM_S} cm/s:",
        {f"35_{t:02d}": round(v, 1) for t, v in values.items()},
    )
    # of the order of 10 cm/s (marker jitter + speed gate), never 0
    assert all(5 < v < 30 for v in values.values())


def test_plausibility_input_checks(skel35):
    with pytest.raises(ValueError, match=r"positions must be \(T, 31, 3\)"):
        foot_skate(np.zeros((4, 30, 3)), skel35, 30.0)
    with pytest.raises(ValueError, match="frame_rate"):
        foot_contact(np.zeros((4, 31, 3)), skel35, 0.0)


def test_path_foot_skates_is_foot_skate_per_motion(data_dir):
    from rgp_zoo.data.mocap.plausibility import GROUND_PERCENTILE, path_foot_skates

    skel, m, _ = _fk(data_dir, 35, 1, every=4)
    a, b = m.values[:40], m.values[40:80]
    stack = np.stack([a, b, np.where(np.arange(40)[:, None] == 3, np.nan, a)])
    got = path_foot_skates(stack, skel, m.frame_rate)
    for k, v in enumerate((a, b)):  # one batched FK gives the same numbers
        assert got[k] == foot_skate(skel.forward_kinematics(v), skel, m.frame_rate,
                                    ground_percentile=GROUND_PERCENTILE)
    assert np.isnan(got[2])  # a non-finite frame: no skate for that motion
    lowest = path_foot_skates(a[None], skel, m.frame_rate, ground_percentile=None)
    assert lowest[0] == foot_skate(skel.forward_kinematics(a), skel, m.frame_rate)
    assert np.isnan(path_foot_skates(stack, skel, None)).all()
    with pytest.raises(ValueError, match=r"\(S, T, D\)"):
        path_foot_skates(a, skel, m.frame_rate)
