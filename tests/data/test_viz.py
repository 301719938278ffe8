import numpy as np
import pytest
from PIL import Image

from rgp_zoo.viz.bands import plot_prediction_bands
from rgp_zoo.viz.skeleton import animate_gif, frame_strip, to_metres


def _walk(tiny_skeleton, n=6):
    v = np.zeros((n, tiny_skeleton.n_channels))
    v[:, 2] = np.linspace(0, 10, n)  # root.tz
    v[:, tiny_skeleton.channel_names().index("thigh.rx")] = np.linspace(-30, 30, n)
    return tiny_skeleton.forward_kinematics(v)


def test_frame_strip_png(tiny_skeleton, tmp_path):
    pos = _walk(tiny_skeleton)
    out = frame_strip(
        tmp_path / "s.png", tiny_skeleton, pos, pos[::-1], n_frames=3, frame_rate=30.0
    )
    im = Image.open(out)
    assert im.format == "PNG" and min(im.size) >= 400


def test_frame_strip_with_chosen_frames_and_phase_notes(tiny_skeleton, tmp_path):
    pos = _walk(tiny_skeleton)
    phases = ["walk"] * 3 + ["blend", "run", "run"]
    out = frame_strip(
        tmp_path / "s.png",
        tiny_skeleton,
        pos,
        pos[::-1],
        frame_rate=30.0,
        frames=[0, 3, 5],
        notes=(phases, phases),
        note_colours={"run": "tab:purple"},
    )
    assert Image.open(out).format == "PNG"
    with pytest.raises(ValueError, match=r"frames must be indices in \[0, 6\)"):
        frame_strip(tmp_path / "t.png", tiny_skeleton, pos, frames=[0, 6])


@pytest.mark.timeout(60)
def test_gif(tiny_skeleton, tmp_path):
    pos = _walk(tiny_skeleton, n=4)
    out = animate_gif(tmp_path / "a.gif", tiny_skeleton, pos, fps=10, prediction=pos)
    im = Image.open(out)
    assert im.format == "GIF" and im.n_frames == 4


def test_to_metres_maps_y_up_to_plot_z(tiny_skeleton):
    p = np.array([[1.0, 2.0, 3.0]])
    m = to_metres(p, tiny_skeleton)
    np.testing.assert_allclose(m, np.array([[1.0, 3.0, 2.0]]) * 2.54 / 0.45 / 100)


def test_bands_from_std_and_samples(tmp_path):
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(30, 4))
    fig = plot_prediction_bands(
        truth,
        truth + 0.1,
        np.full((30, 4), 0.2),
        channels=[0, 3],
        names=["a", "b", "c", "d"],
        path=tmp_path / "b.png",
    )
    assert [ax.get_title() for ax in fig.axes] == ["a", "d"]
    assert Image.open(tmp_path / "b.png").format == "PNG"
    samples = truth + rng.normal(size=(5, 30, 4))
    fig = plot_prediction_bands(
        truth, samples=samples, n_sample_paths=2, frame_rate=30.0
    )
    assert len(fig.axes) == 4


def test_bands_bad_input():
    t = np.zeros((10, 2))
    with pytest.raises(ValueError, match="give mean"):
        plot_prediction_bands(t)
    with pytest.raises(ValueError, match="must match truth"):
        plot_prediction_bands(t, np.zeros((9, 2)))
    with pytest.raises(ValueError, match="channels must be indices"):
        plot_prediction_bands(t, t, channels=[5])
    with pytest.raises(ValueError, match=r"samples must be \(S, 10, 2\)"):
        plot_prediction_bands(t, samples=np.zeros((3, 10, 3)))
