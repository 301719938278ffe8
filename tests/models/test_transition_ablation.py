"""Transition ablations: which controls each ablation feeds, and the gait
statistics against motions whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from rgp_zoo.data.mocap import read_asf
from rgp_zoo.models.transition_ablation import (
    ABLATIONS,
    MOTION_STATISTICS,
    ablation_inputs,
    control_stream,
    motion_statistics,
)

T, SWITCH = 30, 12
WALK = np.arange(40.0)[:, None] * np.ones((1, 2))   # row t holds t
RUN = -1.0 - np.arange(25.0)[:, None] * np.ones((1, 2))  # row t holds -1-t


@pytest.mark.parametrize("ablation", list(ABLATIONS))
def test_each_ablation_switches_what_it_names(ablation):
    end, u = ablation_inputs(ablation, walk_controls=WALK, run_controls=RUN,
                             switch=SWITCH, length=T)
    switch_class, switch_control = ABLATIONS[ablation]
    assert end == ("run" if switch_class else "walk")
    assert u.shape == (T, 2)
    np.testing.assert_array_equal(u[:SWITCH], WALK[:SWITCH])
    after = RUN[: T - SWITCH] if switch_control else WALK[SWITCH:T]
    np.testing.assert_array_equal(u[SWITCH:], after)


def test_ablation_inputs_refuse_what_they_cannot_build():
    with pytest.raises(ValueError, match="unknown transition ablation 'clas'.*class"):
        ablation_inputs("clas", walk_controls=WALK, run_controls=RUN, switch=SWITCH,
                        length=T)
    with pytest.raises(ValueError, match="outside"):
        ablation_inputs("both", walk_controls=WALK, run_controls=RUN, switch=T,
                        length=T)
    with pytest.raises(ValueError, match="needs 30 walking control rows, got 20"):
        ablation_inputs("class", walk_controls=WALK[:20], run_controls=RUN,
                        switch=SWITCH, length=T)
    # switching the control needs only the walk rows before the switch
    ablation_inputs("control", walk_controls=WALK[:SWITCH], run_controls=RUN,
                    switch=SWITCH, length=T)
    with pytest.raises(ValueError, match="needs 18 running control rows .* got 10"):
        ablation_inputs("control", walk_controls=WALK, run_controls=RUN[:10],
                        switch=SWITCH, length=T)


def test_control_stream_strings_pieces_in_order_and_tiles():
    a, b = np.zeros((3, 2)), np.ones((2, 2))
    out = control_stream([a, b], 12)
    np.testing.assert_array_equal(out[:, 0], [0, 0, 0, 1, 1] * 2 + [0, 0])
    np.testing.assert_array_equal(control_stream([a, b], 4), np.concatenate([a, b])[:4])
    with pytest.raises(ValueError, match="one width"):
        control_stream([a, np.ones((2, 3))], 4)
    with pytest.raises(ValueError, match="at least one"):
        control_stream([], 4)
    with pytest.raises(ValueError, match="length must be >= 1"):
        control_stream([a], 0)


@pytest.fixture(scope="module")
def skel35(shared_data):
    return read_asf(shared_data / "cmu" / "subject35" / "35.asf")


def _motion(skel, n=300, rate=30.0, stride_hz=1.25, amplitude=20.0, glide_cm_s=0.0):
    """A T-pose whose hips swing in antiphase at ``stride_hz`` while the root
    glides forward at ``glide_cm_s`` (``(T, D)``, ASF units and degrees)."""
    names = list(skel.channel_names())
    t = np.arange(n) / rate
    v = np.zeros((n, len(names)))
    v[:, names.index("lfemur.rx")] = amplitude * np.sin(2 * np.pi * stride_hz * t)
    v[:, names.index("rfemur.rx")] = -amplitude * np.sin(2 * np.pi * stride_hz * t)
    v[:, names.index("root.tz")] = glide_cm_s * t / skel.cm_per_unit
    return v, tuple(names)


def test_motion_statistics_known_answers(skel35):
    rate, f, amp = 30.0, 1.25, 20.0
    swing, names = _motion(skel35, rate=rate, stride_hz=f, amplitude=amp)
    glide, _ = _motion(skel35, rate=rate, stride_hz=f, amplitude=0.0, glide_cm_s=30.0)
    stats = motion_statistics(np.stack([swing, glide]), names, skel35, rate, first=20)
    assert set(stats) == set(MOTION_STATISTICS)
    assert all(s.shape == (2,) for s in stats.values())
    # the periodogram peak (8x zero padding: bins of 30 / (8 * 280) Hz)
    assert stats["stride_hz"][0] == pytest.approx(f, abs=0.02)
    # a sine of amplitude A has standard deviation A / sqrt(2)
    assert stats["hip_swing_deg"][0] == pytest.approx(amp / np.sqrt(2), rel=0.01)
    assert stats["hip_swing_deg"][1] == 0.0
    # two of the angle channels move; mean |Δθ| of a sine ≈ 4 A f / rate
    n_angles = sum(str(n).rsplit(".", 1)[-1] in ("rx", "ry", "rz") for n in names)
    assert stats["joint_speed_deg_per_frame"][0] == pytest.approx(
        2 * 4 * amp * f / rate / n_angles, rel=0.02)
    assert stats["joint_speed_deg_per_frame"][1] == 0.0
    # a rigid pose gliding at 30 cm/s: both feet stay on the ground and skate at 30
    assert stats["foot_skate_cm_s"][1] == pytest.approx(30.0, rel=1e-6)


def test_motion_statistics_bad_input(skel35):
    v, names = _motion(skel35, n=30)
    with pytest.raises(ValueError, match=r"must be \(S, T, 62\)"):
        motion_statistics(v, names, skel35, 30.0)
    with pytest.raises(ValueError, match="1 frame"):
        motion_statistics(v[None], names, skel35, 30.0, first=29)
    renamed = tuple("hip.rx" if n == "lfemur.rx" else n for n in names)
    with pytest.raises(ValueError, match="lfemur.rx"):
        motion_statistics(v[None], renamed, skel35, 30.0)
    bad = v.copy()
    bad[5, 0] = np.nan
    stats = motion_statistics(bad[None], names, skel35, 30.0)
    assert np.isnan(stats["foot_skate_cm_s"][0])
