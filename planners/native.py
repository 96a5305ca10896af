"""Compiled hot loops: a module of plain Python compiled with Cython at first use, cached.

:func:`load` returns the compiled build of a module written in Cython's pure Python mode
(its source is the one home of its code; see planners/labels.py), or the module itself,
interpreted, where no build can be had. The first use compiles it (Cython to C, then the
system C compiler; a few seconds) into the cache directory, keyed by a hash of the source,
the Cython, Python and compiler versions and the flags, so an edited source or another
interpreter builds anew and every later process just imports the library.

- ``HIERCTL_COMPILED=0`` forces the interpreted module (the reference of the compiled one).
- ``HIERCTL_CACHE_DIR`` sets the cache (default ``$XDG_CACHE_HOME/hierctl``, else
  ``~/.cache/hierctl``); builds go to its ``compiled/`` folder.
- No Cython, no compiler, a failed build or an unwritable cache: a one-line warning and the
  interpreted module, which gives the same results, only slower.

The flags keep the arithmetic IEEE double as Python's: ``-O2`` on x86-64/aarch64 with
``-ffp-contract=off`` (no fused multiply-adds, which round once instead of twice) and
without ``-ffast-math``, so a compiled and an interpreted run give the same numbers.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.util
import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import warnings
from pathlib import Path
from types import ModuleType

CFLAGS = ("-O2", "-ffp-contract=off", "-fno-strict-aliasing", "-fPIC", "-shared")
_LOCK = threading.Lock()
_LOG = logging.getLogger(__name__)
_LOADED: dict[str, ModuleType] = {}


class NativeBuildWarning(UserWarning):
    """The compiled build of a module could not be had; the interpreted one runs."""


def enabled() -> bool:
    """Whether compiled builds are wanted (``HIERCTL_COMPILED`` is not ``0``)."""
    return os.environ.get("HIERCTL_COMPILED", "1").strip().lower() not in ("0", "false", "no")


def cache_dir() -> Path:
    """Where compiled builds are kept."""
    base = os.environ.get("HIERCTL_CACHE_DIR")
    if base:
        return Path(base) / "compiled"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "hierctl" / "compiled"


def _compiler() -> list[str]:
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    return cc.split()


def sources(source_path: Path) -> bytes:
    """What a build compiles: the module's source, then its ``.pxd`` (Cython's augmenting
    declarations), if it has one."""
    pxd = source_path.with_suffix(".pxd")
    return source_path.read_bytes() + (b"\0" + pxd.read_bytes() if pxd.exists() else b"")


def build_key(source: bytes, cc: str) -> str:
    """Hash of what a build depends on: the source, Cython's and Python's versions, the
    compiler's name and the flags (not the compiler's version: asking it costs a process
    start, and a process without a compiler must still find the build it left)."""
    import Cython

    parts = [source, Cython.__version__.encode(), sys.version.encode(), cc.encode()]
    parts.append(" ".join(CFLAGS).encode())
    return hashlib.sha256(b"\0".join(parts)).hexdigest()[:16]


def _build(name: str, source_path: Path, target: Path, cc: list[str]) -> None:
    """Cython → C → a shared library at ``target`` (written aside, then renamed: processes
    building the same key at once each leave a whole library)."""
    from Cython.Compiler.Main import CompilationOptions, compile_single, default_options

    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        # named like the module, so Cython names the module's init function after it
        src = Path(tmp) / f"{name.rpartition('.')[2]}.py"
        shutil.copyfile(source_path, src)
        pxd = source_path.with_suffix(".pxd")
        if pxd.exists():  # its C-level declarations (see sources)
            shutil.copyfile(pxd, src.with_suffix(".pxd"))
        c_file = src.with_suffix(".c")
        options = CompilationOptions(
            default_options, output_file=str(c_file), language_level=3, quiet=True
        )
        result = compile_single(str(src), options, full_module_name=name.rpartition(".")[2])
        if result.num_errors:
            raise RuntimeError(f"Cython reported {result.num_errors} error(s)")
        include = sysconfig.get_paths()["include"]
        out = Path(tmp) / target.name
        cmd = [*cc, *CFLAGS, f"-I{include}", str(c_file), "-o", str(out)]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeError(f"{cc[0]} failed: {last}")
        os.replace(out, target)


def load(name: str) -> ModuleType:
    """The compiled build of module ``name`` (a dotted name of this project), or the
    interpreted module (see the module doc)."""
    with _LOCK:
        if name in _LOADED:
            return _LOADED[name]
        module = _load(name)
        _LOADED[name] = module
        return module


def _load(name: str) -> ModuleType:
    if not enabled():
        return importlib.import_module(name)
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        return importlib.import_module(name)
    source_path = Path(spec.origin)
    try:
        cc = _compiler()
        short = name.rpartition(".")[2]
        suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
        key = build_key(sources(source_path), cc[0])
        target = cache_dir() / f"{short}-{key}{suffix}"
        if not target.exists():
            if shutil.which(cc[0]) is None:
                raise RuntimeError(f"no C compiler {cc[0]!r} found (set CC)")
            _LOG.info("compiling %s into %s (first use, a few seconds)", name, target)
            _build(name, source_path, target, cc)
        return _import_extension(short, target)
    except (ImportError, OSError, RuntimeError, subprocess.SubprocessError) as e:
        # no Cython, a library that does not load, a failed build, an unwritable cache
        why = f"{type(e).__name__}: {e}"
    warnings.warn(
        f"{name}: running interpreted (slower, same results): {why}",
        NativeBuildWarning,
        stacklevel=3,
    )
    return importlib.import_module(name)


def _import_extension(short: str, path: Path) -> ModuleType:
    # the library's init function is named after ``short``; it is not put in sys.modules
    # under the source's name, so the interpreted module stays importable beside it
    loader = importlib.machinery.ExtensionFileLoader(short, str(path))
    spec = importlib.util.spec_from_file_location(short, path, loader=loader)
    if spec is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module
