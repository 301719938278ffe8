"""Small formatting rules the page's sections share."""

from __future__ import annotations

from rgp_zoo._fast.packing import PACK_MAX_SIZE

#: the packing limit as the page writes it ("64 Ki")
PACKED_LIMIT = f"{PACK_MAX_SIZE // 1024} Ki"


def threads_line(t: dict) -> str:
    return ", ".join(f"`{k}={v}`" for k, v in t.items())


def span(values: list[float], fmt: str) -> str:
    """``min–max`` of ``values``, each formatted with ``fmt``."""
    return f"{min(values):{fmt}}–{max(values):{fmt}}"


def target(ok: bool) -> str:
    return "met" if ok else "**not met**"


def mocap_row(rows: list[dict], prec: str, est: str) -> dict | None:
    for r in rows:
        if (r["precision"], r["d_in"], r["m"], r["b"], r["estimator"]) == (
            prec,
            1240,
            100,
            1024,
            est,
        ) and r["share_kernel"]:
            return r
    return None
