"""The C export: any filter's step Function as a self-contained C library.

:func:`export_c` writes the folder (C source and header, the CasADi-generated step, a
driver, Makefile, CMakeLists and README); :func:`build` runs ``make``;
:func:`run_driver` feeds it rows and reads back u and statuses; :func:`time_export`
times an export beside a Python step on the same states. :func:`export_filter` and
:func:`time_filter_export` do the same from a filter's attributes (``flt.export_c`` and
the bench).
See docs/export.md.
"""

from hocbf.export.contract import ExportError
from hocbf.export.daqp_locate import DaqpLocation, DaqpNotFoundError, locate_daqp
from hocbf.export.driver import BuildError, DriverResult, build, run_driver, time_export
from hocbf.export.filter_export import export_filter, time_filter_export
from hocbf.export.writer import Export, export_c

__all__ = [
    "BuildError",
    "DaqpLocation",
    "DaqpNotFoundError",
    "DriverResult",
    "Export",
    "ExportError",
    "build",
    "export_c",
    "export_filter",
    "locate_daqp",
    "run_driver",
    "time_export",
    "time_filter_export",
]
