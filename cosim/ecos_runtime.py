"""ecos (PyPI ``ecospy``) with the Threading Building Blocks runtime it links against, from PyPI ``tbb``.

ecospy's native library needs ``libtbb.so.12`` and finds it only on the dynamic loader's search path. PyPI's
``tbb`` package installs that library into the environment's ``lib/`` folder, which is not on that path, so
a plain ``import ecospy`` fails on a machine without the system package. :func:`import_ecospy` loads the
pip-installed library first (``RTLD_GLOBAL``: the loader then resolves ecospy's dependency to it), so the
environment alone is enough; :func:`ecos_environment` gives the variables a subprocess (the ``ecos`` command,
``proxyfmu``) needs for the same.
"""
from __future__ import annotations

import ctypes
import importlib
import os
import sys
from importlib import metadata
from pathlib import Path
from types import ModuleType

TBB_SONAME = "libtbb.so.12"


class EcosUnavailableError(ImportError):
    """ecospy, or the TBB runtime it needs, is not installed (the message names the package to install)."""


def tbb_library() -> Path | None:
    """Path of the ``libtbb.so.12`` that PyPI ``tbb`` installed into this environment, or None.

    Looked up in the package's own file list first, then in ``<prefix>/lib`` of this interpreter."""
    try:
        for f in metadata.files("tbb") or ():
            if f.name == TBB_SONAME:
                path = Path(f.locate()).resolve()
                if path.exists():
                    return path
    except metadata.PackageNotFoundError:
        pass
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        path = Path(prefix) / "lib" / TBB_SONAME
        if path.exists():
            return path
    return None


def _load_tbb() -> None:
    """Make ``libtbb.so.12`` resolvable for libraries loaded after this call (no-op off Linux)."""
    if not sys.platform.startswith("linux"):
        return
    try:  # the system's copy, if the loader finds one
        ctypes.CDLL(TBB_SONAME, mode=ctypes.RTLD_GLOBAL)
        return
    except OSError:
        pass
    path = tbb_library()
    if path is None:
        raise EcosUnavailableError(
            f"ecospy needs {TBB_SONAME}, which neither the system nor this environment has: "
            f"install it with `{sys.executable} -m pip install tbb` (or the Debian package libtbb12)")
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)


def import_ecospy() -> ModuleType:
    """``ecospy``, imported after its TBB runtime is loaded; :class:`EcosUnavailableError` names what to
    install when either is missing."""
    if "ecospy" in sys.modules:
        return sys.modules["ecospy"]
    _load_tbb()
    try:
        return importlib.import_module("ecospy")
    except ModuleNotFoundError as exc:
        raise EcosUnavailableError(
            f"ecos is not installed: `{sys.executable} -m pip install ecospy tbb` "
            "(or pip install -e '.[test]')") from exc


def ecos_environment(env: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of ``env`` (default: this process's) whose ``LD_LIBRARY_PATH`` also holds the folder of the
    pip-installed ``libtbb.so.12``, for running ecos' own programs as subprocesses."""
    out = dict(os.environ if env is None else env)
    path = tbb_library()
    if path is not None:
        parts = [str(path.parent)] + [p for p in out.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
        out["LD_LIBRARY_PATH"] = os.pathsep.join(dict.fromkeys(parts))
    return out
