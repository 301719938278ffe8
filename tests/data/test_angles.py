"""Euler angles unwrapped in time (no 360-degree jumps inside a trial)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from rgp_zoo.data.mocap.angles import AngleUnwrapWarning, angle_columns, unwrap_angles

NAMES = ("root.tx", "root.ty", "root.tz", "root.rx", "rhumerus.rz", "lfemur.rx")


def _motion(T: int = 50) -> np.ndarray:
    t = np.arange(T)
    v = np.zeros((T, len(NAMES)))
    v[:, 0] = 100 * np.sin(0.1 * t)  # a translation: never unwrapped
    v[:, 0][25:] += 400  # a jump of 400 length units is motion, not a wrap
    v[:, 3] = 5 * np.sin(0.2 * t)
    v[:, 4] = 170 + 0.8 * t  # turns through +180 deg
    v[:, 5] = -20 + 3 * np.cos(0.3 * t)
    return v


def test_a_synthetic_360_degree_wrap_is_unwrapped_and_reported() -> None:
    smooth = _motion()
    wrapped = smooth.copy()
    wrapped[:, 4] = (smooth[:, 4] + 180) % 360 - 180  # as CMU writes it
    assert np.abs(np.diff(wrapped[:, 4])).max() > 300
    with pytest.warns(AngleUnwrapWarning, match=r"35_99.amc.*rhumerus.rz from frame"):
        out, changes = unwrap_angles(wrapped, NAMES, source="35_99.amc")
    np.testing.assert_allclose(out, smooth, atol=1e-9)
    (ch,) = changes
    assert ch.channel == "rhumerus.rz" and ch.max_shift == pytest.approx(360)
    assert ch.first_frame == int(np.argmax(smooth[:, 4] >= 180))


def test_motion_without_wraps_is_left_exactly_as_it_is() -> None:
    v = _motion()
    v[:, 4] = 10.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, changes = unwrap_angles(v, NAMES)
    assert changes == [] and np.array_equal(out, v)
    assert angle_columns(NAMES) == [3, 4, 5]
    with pytest.raises(ValueError, match="channel names"):
        unwrap_angles(v[:, :3], NAMES)


def test_the_loader_unwraps_and_the_exact_reader_does_not(data_dir, tmp_path) -> None:  # noqa: ANN001
    import shutil

    from rgp_zoo.data.mocap import read_amc, read_asf, write_amc
    from rgp_zoo.data.mocap.cmu import cmu_raw_sequences

    src = data_dir / "cmu" / "subject35"
    folder = tmp_path / "cmu" / "subject35"
    folder.mkdir(parents=True)
    shutil.copy(src / "35.asf", folder / "35.asf")
    skel = read_asf(folder / "35.asf")
    m = read_amc(src / "35_01.amc", skel)
    col = m.channel_names.index("rhumerus.rz")
    values = m.values.copy()
    values[40:, col] -= 360.0  # a wrap inside the trial
    write_amc(folder / "35_01.amc", dataclasses.replace(m, values=values))
    assert read_amc(folder / "35_01.amc", skel).values[40, col] == values[40, col]
    with pytest.warns(AngleUnwrapWarning, match="rhumerus.rz from frame 40"):
        (seq,), _ = cmu_raw_sequences(tmp_path, 35, [1], every=1)
    j = seq.y_names.index("rhumerus.rz")
    np.testing.assert_allclose(seq.y[:, j], m.values[:, col], atol=1e-6)
    (raw,), _ = cmu_raw_sequences(tmp_path, 35, [1], every=1, unwrap=False)
    np.testing.assert_allclose(raw.y[40:, j], values[40:, col], atol=1e-6)
