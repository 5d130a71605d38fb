"""``export_c``: a step Function and its metadata as a self-contained C library folder."""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.c_source import inline_min_max
from hocbf.errors import DimensionError
from hocbf.export.contract import ExportError, StepShape, check_step, diag_layout
from hocbf.export.daqp_locate import DaqpLocation, locate_daqp
from hocbf.export.folder import ExportFolder, check_name
from hocbf.export.render import build_values, fill, read_template, replace_at, template_values
from hocbf.runtime import runtime_sources


@dataclass(frozen=True)
class Export:
    """What :func:`export_c` wrote.

    Attributes:
        directory: the export folder (absolute).
        name: the C prefix.
        shape: the step's sizes.
        daqp: the DAQP the build files point at.
        code_bytes: size of the CasADi-generated step code (``<name>_qp_data.c``).
        work_doubles, work_ints: its work arrays (``sz_w``, ``sz_iw``).
        n_post: entries of the post Function's output (0 without one).
    """

    directory: Path
    name: str
    shape: StepShape
    daqp: DaqpLocation
    code_bytes: int
    work_doubles: int
    work_ints: int
    n_post: int = 0

    @property
    def driver(self) -> Path:
        """The driver executable ``make`` builds."""
        return self.directory / f"{self.name}_driver"

    @classmethod
    def load(cls, directory: str | Path) -> Export:
        """The export in ``directory``, read from the ``export.json`` it holds."""
        folder = Path(directory).expanduser().resolve()
        try:
            meta = json.loads((folder / "export.json").read_text())
        except FileNotFoundError:
            raise ExportError(f"{folder} holds no export.json; is it an export folder?") from None
        daqp = meta["daqp"]
        location = DaqpLocation(
            Path(daqp["include"]),
            Path(daqp["library"]) if daqp["library"] else None,
            Path(daqp["source"]) if daqp.get("source") else None,
            bool(daqp["new_api"]),
            daqp["version"],
        )
        work = meta["work"]
        return cls(
            folder,
            meta["name"],
            StepShape(**meta["sizes"]),
            location,
            int(meta["code_bytes"]),
            int(work["sz_w"]),
            int(work["sz_iw"]),
            int(meta.get("n_post", 0)),
        )

    @property
    def row_in(self) -> int:
        """Floats per driver input row: 1 + n + q + n_p."""
        s = self.shape
        return 1 + s.n + s.q + s.n_p


def export_c(
    step_function: ca.Function,
    directory: str | Path,
    name: str,
    *,
    n_states: int,
    n_controls: int,
    n_params: int = 0,
    n_settings: int = 0,
    settings_values: Sequence[float] | np.ndarray = (),
    diag_names: Mapping[str, Any] | Sequence[str] | None = None,
    lower: Sequence[float] | np.ndarray | None = None,
    upper: Sequence[float] | np.ndarray | None = None,
    lower_rate: Sequence[float] | np.ndarray | None = None,
    upper_rate: Sequence[float] | np.ndarray | None = None,
    post_function: ca.Function | None = None,
    daqp: str | Path | None = None,
    force: bool = False,
) -> Export:
    """Write ``step_function`` as C: source, header, CasADi code, driver, build files.

    Args:
        step_function: the filter's step (docs/architecture.md's contract).
        directory: output folder: new, empty, or written by an earlier export (it holds
            the manifest ``.hocbf-export``); see :mod:`hocbf.export.folder`.
        name: C prefix of every symbol and file (:func:`hocbf.export.folder.check_name`:
            an ASCII C identifier, not starting with ``_``, at most 48 characters, not a
            C keyword, header or library function name; lower case advised).
        n_states, n_controls, n_params, n_settings: n, q, n_p, n_s of the contract.
        settings_values: (n_s,) the settings ``<name>_init`` starts from.
        diag_names: the diag vector's layout, name -> slice (``flt.diagnostics``) or
            one name per entry; None names them diag0, diag1, ...
        lower, upper: (q,) the input box ``<name>_init`` starts from (default +-inf);
            time-varying bounds are set per step with ``<name>_set_bounds``.
        lower_rate, upper_rate: (q,) their rates (default 0).
        post_function: optional (z (nz), diag (d)) -> post (d_post) (``flt.post_function``).
        daqp: DAQP location (:func:`hocbf.export.daqp_locate.locate_daqp`); None: CasADi's.
        force: write into a non-empty folder no export wrote (files of the same names
            are replaced; links are replaced, never followed).

    Everything is generated before the folder is touched: a refused name or Function
    leaves nothing behind.

    Returns:
        An :class:`Export` describing the folder; build it with ``make -C directory``.

    Raises:
        ExportError, DimensionError: the name, the folder, the Function or the metadata
            break the contract.
        DaqpNotFoundError: no DAQP at ``daqp``.
    """
    check_name(name)
    shape = check_step(step_function, n_states, n_controls, n_params, n_settings)
    q = shape.q
    settings = _vector(settings_values, n_settings, "settings_values", 0.0)
    bounds = [
        _vector(lower, q, "lower", -math.inf),
        _vector(upper, q, "upper", math.inf),
        _vector(lower_rate, q, "lower_rate", 0.0),
        _vector(upper_rate, q, "upper_rate", 0.0),
    ]
    if np.any(bounds[0] > bounds[1]):
        raise ExportError(f"lower <= upper expected, got lower={bounds[0]}, upper={bounds[1]}")
    layout = diag_layout(diag_names, shape.d)
    location = locate_daqp(daqp)

    data_fn = _dense(step_function, f"{name}_qp_data")
    functions = [data_fn]
    d_post = 0
    if post_function is not None:
        if post_function.n_in() != 2 or post_function.size_in(0) != (shape.nz, 1):
            raise DimensionError("post_function must map (z (nz, 1), diag (d, 1)) -> post")
        post_fn = _dense(post_function, f"{name}_post")
        d_post = post_fn.numel_out(0)
        functions.append(post_fn)
    sizes = {
        key: max(getattr(fn, key)() for fn in functions)
        for key in ("sz_arg", "sz_res", "sz_iw", "sz_w")
    }
    files = _generate_casadi(functions, f"{name}_qp_data")
    code_bytes = len(files[f"{name}_qp_data.c"])

    values = template_values(name, shape, layout, location, sizes, settings, bounds, d_post)
    files[f"{name}.h"] = fill("filter.h.in", values).encode()
    files[f"{name}.c"] = fill("filter.c.in", values).encode()
    files[f"{name}_driver.c"] = fill("driver.c.in", values).encode()
    files.update(runtime_sources())  # the step's outcome: hocbf.runtime's C unit
    build = build_values(name, shape, location, sizes, code_bytes, step_function.name())
    for template, target in (
        ("Makefile.in", "Makefile"),
        ("CMakeLists.txt.in", "CMakeLists.txt"),
        ("README.md.in", "README.md"),
    ):
        files[target] = replace_at(read_template(template), build).encode()
    meta = {
        "name": name,
        "function": step_function.name(),
        "sizes": shape.__dict__,
        "diag": [{"name": n, "start": a, "stop": b} for n, a, b in layout],
        "settings_values": settings.tolist(),
        "bounds": {
            k: v.tolist()
            for k, v in zip(("lower", "upper", "lower_rate", "upper_rate"), bounds, strict=True)
        },
        "daqp": {
            "version": location.version,
            "include": str(location.include_dir),
            "library": str(location.library or ""),
            "source": str(location.source_dir or ""),
            "new_api": location.new_api,
        },
        "code_bytes": code_bytes,
        "n_post": d_post,
        "work": sizes,
    }
    files["export.json"] = (json.dumps(meta, indent=2, default=_json_float) + "\n").encode()
    folder = ExportFolder(directory, force=force)
    try:
        for file_name, data in files.items():
            folder.write(file_name, data)
    finally:
        folder.close()
    out = folder.path
    return Export(out, name, shape, location, code_bytes, sizes["sz_w"], sizes["sz_iw"], d_post)


def _dense(fn: ca.Function, new_name: str) -> ca.Function:
    """The same map with dense outputs (C buffers are then plain column-major arrays)."""
    shapes = [(fn.name_in(i), fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
    if fn.is_a("SXFunction"):
        sx_args = [ca.SX.sym(*shape) for shape in shapes]
        sx_outs = [ca.densify(o) for o in fn.call(sx_args)]
        return ca.Function(new_name, sx_args, sx_outs, fn.name_in(), fn.name_out())
    mx_args = [ca.MX.sym(*shape) for shape in shapes]
    mx_outs = [ca.densify(o) for o in fn.call(mx_args)]
    return ca.Function(new_name, mx_args, mx_outs, fn.name_in(), fn.name_out())


def _generate_casadi(functions: list[ca.Function], stem: str) -> dict[str, bytes]:
    """CasADi C code of ``functions``: {``stem``.c: bytes, ``stem``.h: bytes}, generated in
    a private temporary folder (CasADi writes by path; the export folder is written only
    through :class:`ExportFolder`)."""
    gen = ca.CodeGenerator(
        f"{stem}.c",
        {"with_header": True, "casadi_real": "double", "casadi_int": "long long int"},
    )
    for fn in functions:
        gen.add(fn)
    with tempfile.TemporaryDirectory(prefix="hocbf-export-") as tmp:
        gen.generate(tmp + "/")
        files = {f"{stem}{ext}": (Path(tmp) / f"{stem}{ext}").read_bytes() for ext in (".c", ".h")}
    files[f"{stem}.c"] = inline_min_max(files[f"{stem}.c"].decode()).encode()
    return files


def _vector(value: Any, size: int, what: str, default: float) -> np.ndarray:
    if value is None:
        return np.full(size, default)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise DimensionError(f"{what} must have {size} entries, got {arr.size}")
    return arr


def _json_float(value: Any) -> Any:
    return float(value)
