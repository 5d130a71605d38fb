"""Where the DAQP an export links comes from: never copied, always referenced.

Three kinds of location are understood:

* the CasADi wheel (default): ``casadi/include/daqp/`` and ``casadi/libdaqpstat.a``,
  installed with CasADi, a dependency of hocbf;
* an install prefix or build folder: a folder with DAQP's ``api.h`` (in it, in
  ``include/`` or ``include/daqp/``) and a static library ``libdaqpstat.a`` or
  ``libdaqp.a`` (in it, ``lib/`` or ``build/``);
* a source tree (DAQP's git checkout, or ``csrc/`` of its PyPI sdist): ``include/api.h``
  and ``src/api.c``; the export's Makefile then compiles DAQP's sources from there.

DAQP changed its update entry from ``update_ldp(mask, work)`` to
``daqp_update_ldp(mask, work, qp)`` (with ``DAQP_UPDATE_*`` masks); which one a location
has is read from its ``utils.h`` and handed to the C code as ``HOCBF_DAQP_NEW_API``.
"""

from __future__ import annotations

import importlib.metadata
import re
from dataclasses import dataclass
from pathlib import Path

from hocbf.errors import HocbfError
from hocbf.runtime import daqp_new_api


class DaqpNotFoundError(HocbfError, FileNotFoundError):
    """No usable DAQP (headers and a library or sources) at the given location."""


@dataclass(frozen=True)
class DaqpLocation:
    """A DAQP the export compiles against.

    Attributes:
        include_dir: folder holding ``api.h`` (absolute).
        library: the static library to link, or None for a source tree.
        source_dir: folder of DAQP's ``*.c`` (a source tree), else None.
        new_api: True when ``utils.h`` declares ``daqp_update_ldp``.
        version: what is known of its version, for the export's README.
    """

    include_dir: Path
    library: Path | None
    source_dir: Path | None
    new_api: bool
    version: str

    @property
    def sources(self) -> list[Path]:
        """DAQP's C files to compile (empty when a library is linked)."""
        return [] if self.source_dir is None else sorted(self.source_dir.glob("*.c"))


def locate_daqp(path: str | Path | None = None) -> DaqpLocation:
    """The DAQP at ``path`` (see the module docstring), or CasADi's when ``path`` is None.

    Raises:
        DaqpNotFoundError: nothing usable there; the message lists what was looked for.
    """
    if path is None:
        return _casadi_daqp()
    root = Path(path).expanduser().resolve()
    if not root.is_dir():
        raise DaqpNotFoundError(f"DAQP location {root} is not a folder")
    if (root / "src" / "api.c").is_file() and (root / "include" / "api.h").is_file():
        include = root / "include"
        return DaqpLocation(
            include, None, root / "src", daqp_new_api(include), _source_version(root)
        )
    header = _find(root, ("include/daqp", "include", "."), ("api.h",))
    library = _find(root, ("lib", "build", "."), ("libdaqpstat.a", "libdaqp.a"))
    if header is None or library is None:
        raise DaqpNotFoundError(
            f"no DAQP at {root}: expected a source tree (include/api.h and src/api.c) or "
            "headers (api.h in ., include/ or include/daqp/) and a static library "
            "(libdaqpstat.a or libdaqp.a in ., lib/ or build/)"
        )
    include = header.parent
    return DaqpLocation(include, library, None, daqp_new_api(include), f"DAQP at {root}")


def _casadi_daqp() -> DaqpLocation:
    import casadi

    root = Path(casadi.__file__).resolve().parent
    include, library = root / "include" / "daqp", root / "libdaqpstat.a"
    if not (include / "api.h").is_file() or not library.is_file():
        raise DaqpNotFoundError(
            f"this CasADi ({root}) ships no DAQP (looked for include/daqp/api.h and "
            "libdaqpstat.a); pass daqp=PATH to a DAQP source tree or install"
        )
    version = importlib.metadata.version("casadi")
    return DaqpLocation(
        include, library, None, daqp_new_api(include), f"the DAQP bundled with CasADi {version}"
    )


def _find(root: Path, subdirs: tuple[str, ...], names: tuple[str, ...]) -> Path | None:
    """The first existing root/sub/name, names tried in order, then subdirs."""
    for name in names:
        for sub in subdirs:
            if (root / sub / name).is_file():
                return (root / sub / name).resolve()
    return None


def _source_version(root: Path) -> str:
    """The version a source tree states (an sdist's PKG-INFO, or CMake's project()),
    else its path."""
    for candidate in (root.parent / "PKG-INFO", root / "PKG-INFO"):
        if candidate.is_file():
            match = re.search(r"^Version:\s*(\S+)", candidate.read_text(), re.MULTILINE)
            if match:
                return f"DAQP {match.group(1)} (sources at {root})"
    cmake = root / "CMakeLists.txt"
    if cmake.is_file():
        match = re.search(r"project\([^)]*VERSION\s+([0-9.]+)", cmake.read_text())
        if match:
            return f"DAQP {match.group(1)} (sources at {root})"
    return f"DAQP sources at {root}"
