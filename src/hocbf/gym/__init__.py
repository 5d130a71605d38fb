"""Gymnasium integration (optional extra ``hocbf[gym]``): a safety filter on every action.

:class:`SafetyFilterWrapper` filters the actions of one environment. For vector
environments, wrap each sub-environment before vectorising (per-sub-env filtering, one
filter per sub-environment); see the class docstring.
"""

try:
    import gymnasium  # noqa: F401
except ModuleNotFoundError as exc:  # pragma: no cover - depends on the install
    raise ModuleNotFoundError(
        "hocbf.gym needs gymnasium: pip install 'hocbf[gym]' (or pip install gymnasium)"
    ) from exc

from hocbf.gym.wrapper import SafetyFilterWrapper, filter_vector_env

__all__ = ["SafetyFilterWrapper", "filter_vector_env"]
