"""The text of an export: the C templates filled with a step's sizes, bounds, settings and
diagnostics layout (``string.Template``), and the build files (``@key@`` tokens, since
Make and CMake use ``$`` themselves)."""

from __future__ import annotations

import math
import string
from importlib import resources

import numpy as np

from hocbf.export.contract import ExportError


def c_list(values: np.ndarray) -> str:
    """A C initialiser list (at least one entry) with INFINITY for infinite entries."""
    if values.size == 0:
        return "0.0"

    def one(v: float) -> str:
        if math.isinf(v):
            return "INFINITY" if v > 0 else "-INFINITY"
        if math.isnan(v):
            return "NAN"
        return repr(float(v))

    return ", ".join(one(float(v)) for v in values)


def template_values(name, shape, layout, location, sizes, settings, bounds, d_post) -> dict:
    from hocbf import __version__

    upper = name.upper()
    table = (
        "\n".join(f" *   {label:<20s} diag[{a}:{b}]" for label, a, b in layout) or " *   (empty)"
    )
    defines = "\n".join(
        f"#define {upper}_DIAG_{label.upper()}_OFFSET {a}\n"
        f"#define {upper}_DIAG_{label.upper()}_SIZE {b - a}"
        for label, a, b in layout
    )
    if d_post:
        post_body = (
            "    ws->arg[0] = ws->z;\n    ws->arg[1] = ws->diag;\n    ws->res[0] = out;\n"
            f"    return {name}_post(ws->arg, ws->res, ws->iw, ws->w, 0) == 0 ? 0 : -1;"
        )
    else:
        post_body = "    (void)ws;\n    (void)out;\n    return -1;"
    m = shape.nz + shape.k
    return {
        "name": name,
        "NAME": upper,
        "hocbf_version": __version__,
        "n": shape.n,
        "q": shape.q,
        "n_p": shape.n_p,
        "n_s": shape.n_s,
        "n_s_1": max(1, shape.n_s),
        "nz": shape.nz,
        "k": shape.k,
        "k_1": max(1, shape.k),
        "m": m,
        "d": shape.d,
        "d_1": max(1, shape.d),
        "d_post": d_post,
        "d_post_1": max(1, d_post),
        "diag_table": table,
        "diag_defines": defines,
        "sz_arg": sizes["sz_arg"],
        "sz_res": sizes["sz_res"],
        "sz_iw": sizes["sz_iw"],
        "sz_w": sizes["sz_w"],
        "sz_arg_1": max(9, sizes["sz_arg"]),
        "sz_res_1": max(9, sizes["sz_res"]),
        "sz_iw_1": max(1, sizes["sz_iw"]),
        "sz_w_1": max(1, sizes["sz_w"]),
        "new_api": int(location.new_api),
        "lower": c_list(bounds[0]),
        "upper": c_list(bounds[1]),
        "lower_rate": c_list(bounds[2]),
        "upper_rate": c_list(bounds[3]),
        "settings": c_list(settings),
        "post_body": post_body,
    }


def build_values(name, shape, location, sizes, code_bytes, function) -> dict:
    from hocbf import __version__

    return {
        "name": name,
        "NAME": name.upper(),
        "hocbf_version": __version__,
        "function": function,
        "daqp_version": location.version,
        "daqp_inc": str(location.include_dir),
        "daqp_lib": str(location.library or ""),
        "daqp_lib_text": str(location.library or f"none: compiled from {location.source_dir}"),
        "daqp_src": str(location.source_dir or ""),
        "new_api": str(int(location.new_api)),
        "n": str(shape.n),
        "q": str(shape.q),
        "n_p": str(shape.n_p),
        "n_s": str(shape.n_s),
        "nz": str(shape.nz),
        "k": str(shape.k),
        "code_bytes": str(code_bytes),
        "sz_w": str(sizes["sz_w"]),
        "sz_iw": str(sizes["sz_iw"]),
    }


def read_template(template: str) -> str:
    return (resources.files("hocbf.export") / "templates" / template).read_text()


def fill(template: str, values: dict) -> str:
    return string.Template(read_template(template)).substitute(values)


def replace_at(text: str, values: dict) -> str:
    """Replace @key@ tokens (build files use $ and ${} themselves)."""
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    if "@" in text.replace("$@", ""):
        leftover = [w for w in text.split() if w.count("@") >= 2]
        if leftover:
            raise ExportError(f"unfilled placeholders in a build template: {leftover[:3]}")
    return text
