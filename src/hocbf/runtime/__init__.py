"""The C runtime of a step's outcome: one C unit (``step_outcome.h`` with ``step_outcome.c``
and ``least_violation.c``) stating DAQP's
set-up and cold solve (both DAQP update APIs), the verdict, the certificate of
infeasibility and the certified least-violation fallback of :mod:`hocbf.qp` in C.

The export copies it next to the generated filter (:mod:`hocbf.export.writer`) and
compiles it against the one DAQP the export is built with; the rollout's chunk loop
(:mod:`hocbf.sim.chunk_loop`) compiles it inline against the CasADi wheel's DAQP (the
export's default) and calls ``hocbf_step_outcome`` at every step, as the export does.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

SOURCES = ("step_outcome.h", "step_outcome.c", "least_violation.c")
"""The unit's files, as they are copied into an export folder."""


def runtime_sources() -> dict[str, bytes]:
    """{file name: bytes} of the unit, for an export folder."""
    root = resources.files(__name__)
    return {name: root.joinpath(name).read_bytes() for name in SOURCES}


def daqp_new_api(include: Path) -> bool:
    """True when the DAQP whose headers are in ``include`` has the update entry
    ``daqp_update_ldp(mask, work, qp)`` (DAQP >= 0.6; ``HOCBF_DAQP_NEW_API``), False for
    the older ``update_ldp(mask, work)``: read from its ``utils.h``."""
    utils = include / "utils.h"
    return utils.is_file() and "daqp_update_ldp" in utils.read_text(errors="replace")


def runtime_inline() -> str:
    """The unit as one C text for a library built against the CasADi wheel's DAQP
    (``-I<casadi>/include``, headers under ``daqp/``): the rollout's chunk loop."""
    import casadi

    new_api = daqp_new_api(Path(casadi.__file__).parent / "include" / "daqp")
    files = runtime_sources()
    header = files["step_outcome.h"].decode()
    body = "".join(
        files[name].decode().replace('#include "step_outcome.h"\n', "")
        for name in ("step_outcome.c", "least_violation.c")
    )
    prefix = f"#define HOCBF_DAQP_IN_SUBDIR 1\n#define HOCBF_DAQP_NEW_API {int(new_api)}\n"
    return prefix + header + body
