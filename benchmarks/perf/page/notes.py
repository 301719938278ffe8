"""The page's hand-written paragraphs (not rendered from the results)."""

from __future__ import annotations

#: hand-written: the switch in front of the CPU tuning (rgp_zoo._fast)
CPU_TUNING = [
    "## The CPU tuning switch",
    "",
    "Everything on this page that was written only to make CPU steps faster lives "
    "in `rgp_zoo._fast`, behind one switch: `RGP_ZOO_FAST=1` (the default, and "
    "what every table here and every committed result ran) selects the tuned "
    "pieces, `RGP_ZOO_FAST=0` the plain reference path beside each (JAX's own "
    "reverse passes for the hand-written VJPs, NumPyro's Cholesky transform, "
    "`jax.random.normal`, NumPyro's key split per site, no parameter packing, no "
    "step or initialisation cache, no `mallopt` and no BLAS thread setting). "
    "Values agree on both paths and gradients to rounding "
    "(`tests/fast/test_equivalence.py`); the key pool's draws are another, "
    "equally valid stream. The module docstrings of `rgp_zoo._fast` give the "
    "measurements behind each piece.",
    "",
]


#: hand-written: measurements quoted from the library's docstrings, once
CODE_MEASUREMENTS = [
    "## Measurements behind the code",
    "",
    "Numbers measured once on the 2-core machines when the library took its "
    "present shape, kept here rather than in its docstrings (the CPU tuning's "
    "own are in the module docstrings of `rgp_zoo._fast`):",
    "",
    "- `rgp_zoo.gp.stack`: a Python loop over the skeleton GP-NARX's 29 CMU "
    "joints compiled 2666 fused kernels in 11-16 s of XLA compile; a stack is "
    "one layer's operations whatever the number of layers (about 100 fused "
    "kernels). The loop of per-joint layers took 11.7-13.6 s to compile at the "
    "thesis sizes (M = 100, L = 20, 328 windows, float64).",
    "- `rgp_zoo.models.latent_rgp` windows: building the lagged windows as one "
    "operation instead of `lags` slices and a concatenation removed, with their "
    "transposes, 125 of the 900 fused kernels of the latent RGP's step and about "
    "2 s of its compile time.",
    "- `rgp_zoo.models.ridge_ar`: simulating 4 candidates together, whose "
    "weights (about 0.6 MB each for 20 lags of 62 channels) stay in cache for "
    "all steps, ran 2.5x faster than streaming every candidate's weights "
    "through each step.",
    "",
]


#: hand-written: the note on the jaxlib hang (rgp_zoo._fast.hazards)
HANG_NOTE = [
    "The GP layer warns when it traces a batch of more than two Choleskys on "
    "jaxlib 0.10 without that flag (`rgp_zoo._fast.hazards`). The standalone "
    "reproducer is `python benchmarks/repro_batched_cholesky_hang.py` (exit 3 "
    "when a call hangs; `ok` with the flag). No upstream report of the hang was "
    "found in JAX's tracker (https://github.com/jax-ml/jax/issues); that "
    "reproducer is what one would carry.",
    "",
]
