"""The compiled-code cache never loads a library someone else could have planted."""

import os
import stat
import subprocess
import warnings

import casadi as ca
import pytest

from hocbf.core import compile_cache, compiled
from hocbf.core.compiled import CompiledFunction

pytestmark = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler")

X = ca.SX.sym("x", 2)
FUNCTION = ca.Function("f", [X], [ca.sin(X) + X[0] * X[1]])


def plant(path, marker):
    """A shared library whose constructor creates ``marker`` when it is loaded."""
    source = path.with_suffix(".c")
    source.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void planted(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) fclose(f);\n'
        "}\n"
    )
    cc = compiled.find_compiler()
    subprocess.run([cc, "-shared", "-fPIC", str(source), "-o", str(path)], check=True)
    source.unlink()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(folder))
    monkeypatch.setattr(compile_cache, "_WARNED", set())
    return folder


def test_cache_folder_is_created_private(cache):
    assert CompiledFunction(FUNCTION, "jit").compiled
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700
    (library,) = cache.glob("*.so")
    assert stat.S_IMODE(os.stat(library).st_mode) & 0o022 == 0


def test_library_writable_by_others_is_not_loaded(cache, tmp_path):
    cache.mkdir(mode=0o700)
    path, _ = compiled.library_path(FUNCTION, compiled.find_compiler())
    marker = tmp_path / "planted-ran"
    plant(path, marker)
    os.chmod(path, 0o666)
    with pytest.warns(RuntimeWarning, match="not loading the cached library.*writable by group"):
        fn = CompiledFunction(FUNCTION, "jit")
    assert not marker.exists()
    assert fn.compiled  # built afresh in a private folder, and checked against the VM


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="needs root to chown")
def test_library_owned_by_another_user_is_not_loaded(cache, tmp_path):
    cache.mkdir(mode=0o700)
    path, _ = compiled.library_path(FUNCTION, compiled.find_compiler())
    marker = tmp_path / "planted-ran"
    plant(path, marker)
    os.chmod(path, 0o755)
    os.chown(path, 65534, -1)
    with pytest.warns(RuntimeWarning, match="owned by uid 65534"):
        CompiledFunction(FUNCTION, "jit")
    assert not marker.exists()


def test_shared_cache_folder_is_not_used_and_warns_once(cache, tmp_path):
    cache.mkdir()
    os.chmod(cache, 0o777)
    path, _ = compiled.library_path(FUNCTION, compiled.find_compiler())
    marker = tmp_path / "planted-ran"
    plant(path, marker)
    os.chmod(path, 0o700)  # the file looks fine, but anyone could have put it there
    with pytest.warns(RuntimeWarning, match="not using the compiled-code cache"):
        assert CompiledFunction(FUNCTION, "jit").compiled
    assert not marker.exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once: the second build is silent
        assert CompiledFunction(FUNCTION, "jit").compiled


def test_symlinked_library_is_not_loaded(cache, tmp_path):
    cache.mkdir(mode=0o700)
    path, _ = compiled.library_path(FUNCTION, compiled.find_compiler())
    marker = tmp_path / "planted-ran"
    elsewhere = tmp_path / "elsewhere.so"
    plant(elsewhere, marker)
    path.symlink_to(elsewhere)
    with pytest.warns(RuntimeWarning, match="is a symlink"):
        CompiledFunction(FUNCTION, "jit")
    assert not marker.exists()
