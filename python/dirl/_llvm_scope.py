"""Keeps PyTorch's triton working in a process that renders with Mesa's GL drivers.

Mesa's GL drivers (llvmpipe, and radeonsi on AMD GPUs) link the system's LLVM, and Mesa's
loader opens them with ``RTLD_GLOBAL``: from the first GL display on, every symbol of the
system's ``libLLVM`` is in the process's global scope. triton's ``libtriton.so`` carries an
LLVM of its own, and exports its symbols; the dynamic linker binds a library's references to
the global scope before the library's own definitions, so a ``libtriton.so`` loaded after that
runs its static initialisers against the system's LLVM (``llvm::cl::Option::addArgument`` of
another LLVM version) and the process dies with a segmentation fault. torch loads triton when
an optimiser first steps, so rendering and then training crashed.

:func:`before_gl` runs inside dirl (the Rust renderer calls it just before it creates a GL
instance, never for Vulkan): it loads the libraries that carry their own LLVM, when they are
installed and not loaded yet, with ``RTLD_LOCAL | RTLD_NOW``, so that all their references are
bound to themselves while the system's LLVM is not yet global. Importing them later (``import
triton``, torch's optimisers) finds them loaded. Nothing is imported: torch is not loaded by
this. docs/rendering.md, "Beside PyTorch", has the details.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
import warnings
from pathlib import Path

#: (top-level package, its shared library carrying LLVM, relative to the package's folder).
LLVM_CARRIERS: tuple[tuple[str, str], ...] = (("triton", "_C/libtriton.so"),)

_loaded: list[ctypes.CDLL] = []  # kept referenced: never unloaded


def carrier_paths() -> list[Path]:
    """The installed, not yet imported libraries of :data:`LLVM_CARRIERS` (found without
    importing their packages)."""
    out = []
    for package, rel in LLVM_CARRIERS:
        if package in sys.modules:
            continue  # imported already: its library was bound before any GL display
        try:
            spec = importlib.util.find_spec(package)
        except (ImportError, ValueError):
            continue
        for folder in (spec.submodule_search_locations or []) if spec else []:
            lib = Path(folder) / rel
            if lib.is_file():
                out.append(lib)
    return out


def before_gl() -> None:
    """Loads the libraries of :func:`carrier_paths` with their references bound to themselves.
    Never raises: a library that fails to load is reported as a warning."""
    for lib in carrier_paths():
        try:
            _loaded.append(ctypes.CDLL(str(lib), mode=os.RTLD_LOCAL | os.RTLD_NOW))
        except OSError as e:
            warnings.warn(f"dirl: could not preload {lib} before GL rendering ({e}); "
                          "importing it after a GL render may crash", RuntimeWarning, stacklevel=2)
