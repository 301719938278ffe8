"""What any forecaster trained on subject 35 can reach on another person (issue 23).

For each test trial of the ``cross_subject`` suite's dataset, in the honest
protocol's units (training statistics of subject 35's walks, as the harness
scores them, :func:`rgp_zoo.bench.scoring.scoring_normalisers`), over the frames
after the 20-frame seed window:

* **own-mean oracle**: predicting the trial's *own* per-channel mean over those
  frames (it knows the person's offsets exactly, and nothing about the motion) —
  the part of the error that only a forecast of the motion itself can remove;
* **training mean**: predicting subject 35's mean (no offset correction);
* the channels that carry most of the oracle's error, with the trial's spread
  against subject 35's training spread (degrees or cm, original units).

No model is fitted; it reads the data only::

    python benchmarks/cross_subject_floor.py [--data-dir ../shared/data] [--top 6]
"""

from __future__ import annotations

import argparse

import numpy as np

from rgp_zoo.bench.scoring import scoring_normalisers
from rgp_zoo.bench.spec import load_suite
from rgp_zoo.data.mocap.trials import load_amc_dataset

SEED_LENGTH = 20


def floor_table(data_dir: str, top: int) -> list[dict]:
    """One row per test trial: oracle and training-mean MSE, the top channels."""
    suite = load_suite("cross_subject")
    (spec,) = suite.custom_datasets.values()
    ds = load_amc_dataset(spec, data_dir)
    norms = scoring_normalisers(ds.train, ds.test, "honest")
    y_train = np.concatenate([np.asarray(s.y, dtype=np.float64) for s in ds.train])
    train_std = y_train.std(axis=0)
    rows = []
    for seq, norm in zip(ds.test, norms, strict=True):
        y = np.asarray(seq.y, dtype=np.float64)[SEED_LENGTH:]
        scale = np.where(norm.y_std > 0, norm.y_std, np.inf)
        oracle = (((y - y.mean(axis=0)) / scale) ** 2).mean(axis=0)  # (D_y,)
        train_mean = (((y - norm.y_mean) / scale) ** 2).mean()
        order = np.argsort(oracle)[::-1][:top]
        rows.append(
            {
                "trial": seq.name,
                "oracle": float(oracle.mean()),
                "train_mean": float(train_mean),
                "top_share": float(oracle[order].sum() / oracle.sum()),
                "top": [
                    (seq.y_names[i], float(y[:, i].std()), float(train_std[i]))
                    for i in order
                ],
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="../shared/data")
    parser.add_argument("--top", type=int, default=6)
    args = parser.parse_args()
    rows = floor_table(args.data_dir, args.top)
    print(
        "| trial | own-mean oracle MSE | training-mean MSE | top channels' share "
        "| top channels (trial std / subject-35 training std) |"
    )
    print("|---|---:|---:|---:|---|")
    for r in rows:
        top = ", ".join(f"{n} {a:.2f}/{b:.2f}" for n, a, b in r["top"])
        print(
            f"| {r['trial']} | {r['oracle']:.3f} | {r['train_mean']:.3f} | "
            f"{r['top_share']:.2f} | {top} |"
        )


if __name__ == "__main__":
    main()
