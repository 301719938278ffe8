"""XLA compile time of standard-normal draws: shaped or flat (``standard_normal``).

A function that draws noise of the latent RGP's shapes (the initial window
``(B, L, D)``, the recursion ``(T, B, D)``, q(u) of f ``(D, M)`` and of g
``(P, M)``) and sums a nonlinear function of each is compiled ahead of time with
the draws written two ways: ``jax.random.normal(key, shape)``, and
:func:`rgp_zoo._fast.noise.standard_normal` (one flat draw of ``prod(shape)`` values,
reshaped). They give identical values (partitionable threefry); only XLA's compile
differs. Each form is lowered afresh and compiled ``--reps`` times, interleaved,
after one warm-up round (only the compile is timed); the table gives the median
seconds and the ratio to the shaped form::

    python benchmarks/perf_noise.py [--reps 5]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo._fast.noise import standard_normal

#: the latent RGP's noise shapes at the thesis sizes (B = 10, L = 20, D = 2, T = 50,
#: M = 100, P = 62)
SHAPES = ((10, 20, 2), (50, 10, 2), (2, 100), (62, 100))


def _draw(form: str, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    if form == "shaped":
        return jax.random.normal(key, shape)
    return standard_normal(key, shape)


def _program(form: str, shapes: tuple[tuple[int, ...], ...]):  # noqa: ANN202
    def f(key, scale):  # noqa: ANN001, ANN202
        keys = jax.random.split(key, len(shapes))
        return sum(jnp.sum(jnp.sin(scale[i] * _draw(form, keys[i], s)))
                   for i, s in enumerate(shapes))

    return jax.jit(f).trace(jax.random.PRNGKey(0), jnp.arange(1.0, 1.0 + len(shapes)))


def measure(reps: int = 5) -> list[dict]:
    """Median XLA compile seconds per (draw count, form)."""
    rows = []
    for shapes in (SHAPES, SHAPES * 2):
        traced = {f: _program(f, shapes) for f in ("shaped", "standard_normal")}
        times: dict[str, list[float]] = {f: [] for f in traced}
        for rep in range(reps + 1):
            for form, tr in traced.items():
                low = tr.lower()  # a fresh lowering: a Lowered keeps its executable
                jax.clear_caches()
                t0 = time.perf_counter()
                low.compile()
                if rep:  # the first round warms the compiler up
                    times[form].append(time.perf_counter() - t0)
        ref = float(np.median(times["shaped"]))
        for form, t in times.items():
            rows.append({"draws": len(shapes), "form": form,
                         "compile_s": float(np.median(t)),
                         "x_shaped": float(np.median(t)) / ref})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    print("| draws | form | compile s (median) | x shaped |")
    print("|---:|---|---:|---:|")
    for r in measure(args.reps):
        print(f"| {r['draws']} | {r['form']} | {r['compile_s']:.3f} | {r['x_shaped']:.2f} |")


if __name__ == "__main__":
    main()
