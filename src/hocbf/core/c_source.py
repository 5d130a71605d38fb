"""Rewrites of CasADi's generated C applied before it is compiled (the cache, the export).

CasADi's ``casadi_fmin``/``casadi_fmax`` return C99 ``fmin``/``fmax``, which gcc does not
inline without ``-ffast-math`` (NaN handling): every min and max is a call into libm. The
Panda's QP (55) step makes about 50 of them, 10 % of its exported time. The rewrite states
the same function inline, value for value with glibc's (of two equal arguments the first,
so ``fmin(+0, -0)`` is +0; a NaN argument gives the other one): tests/core/test_c_source.py
compares the two on every pair of special values, signs of zero included.
"""

from __future__ import annotations

# (CasADi 3.8's body, the inline statement of the same value); a template that changes
# is left as it is (the call stays, the values are the same)
_REWRITES = (
    ("return fmin(x, y);", "return (x <= y || y != y) ? x : y;"),
    ("return fmax(x, y);", "return (x >= y || y != y) ? x : y;"),
)


def inline_min_max(source: str) -> str:
    """``source`` with CasADi's fmin/fmax helpers stated inline (the same values)."""
    for old, new in _REWRITES:
        source = source.replace(old, new)
    return source
