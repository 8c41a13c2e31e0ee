"""CasADi functions made fast to call: C code generation into a cache, buffered evaluation.

:func:`compile_function` turns an SX ``casadi.Function`` into native code: CasADi writes C,
the system C compiler builds a shared library with ``-O2 -march=native -ffp-contract=off``
(:func:`cflags`: this CPU's instruction set, ~30 % off a QP step function's evaluation,
without fused multiply-adds, so the values are bit-identical to a plain ``-O2`` build; plain
``-O2`` where the compiler rejects ``-march=native``), and ``casadi.external`` loads it.
Libraries live in a cache directory (``$HYBRID_QP_CACHE``, else
``$XDG_CACHE_HOME/hybrid_qp/generated``, else ``~/.cache/hybrid_qp/generated``), one per
function, named by a hash of the function's serialised expression graph, CasADi's version,
the compiler command and (with ``-march=native``) the CPU's model and feature flags, so that
a cache shared by different machines never loads another CPU's code: any change of robot,
partition or formulation changes the
expression and so the key; an unchanged function is built once per machine. A build prints
one line to stderr. Where no compiler is found (``$CC``, else ``cc`` / ``gcc`` on the path),
or with ``HYBRID_QP_NO_COMPILE=1``, the function runs in CasADi's SX virtual machine
instead: same values, slower.

:class:`Buffered` calls a function through ``casadi.FunctionBuffer`` on preallocated numpy
arrays: ~1 us per call instead of the ~50-100 us of a keyword call with numpy/DM
conversions. Outputs are dense, reshaped column-major like ``casadi.DM``.

Every file of the cache is written to a temporary name in the cache directory and renamed
into place, so concurrent runs (a bench's worker pool) never see a half-written library.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from hybrid_qp.exceptions import HybridQPError

__all__ = ["Buffered", "cache_dir", "cflags", "compile_function", "compiler", "CFLAGS",
           "NATIVE_FLAGS"]

#: Flags of every build (``-O2``; ``-fPIC -shared`` for a loadable library).
CFLAGS = ("-O2", "-fPIC", "-shared")
#: Added where the compiler accepts them: this CPU's instructions, no contraction into FMAs.
NATIVE_FLAGS = ("-march=native", "-ffp-contract=off")

_FLAGS: dict[str, tuple[str, ...]] = {}  # per process: compiler -> its flags

_LOADED: dict[str, ca.Function] = {}   # per process: key -> loaded external function


def cache_dir() -> Path:
    """Where compiled functions are kept (module docstring)."""
    env = os.environ.get("HYBRID_QP_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "hybrid_qp" / "generated"


def compiler() -> str | None:
    """The C compiler used (``$CC``, ``cc`` or ``gcc`` on the path), or None (VM only)."""
    if os.environ.get("HYBRID_QP_NO_COMPILE", "") not in ("", "0"):
        return None
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def cflags(cc: str) -> tuple[str, ...]:
    """The flags of a build with ``cc``: :data:`CFLAGS` plus :data:`NATIVE_FLAGS` when
    ``cc`` compiles a trivial library with them (probed once per process)."""
    flags = _FLAGS.get(cc)
    if flags is None:
        flags = CFLAGS
        with tempfile.TemporaryDirectory(prefix="hybrid_qp_probe_") as tmp:
            src = Path(tmp) / "probe.c"
            src.write_text("double hq_probe(double x) { return 2.0 * x; }\n")
            proc = subprocess.run([cc, *CFLAGS, *NATIVE_FLAGS, str(src), "-o",
                                   str(Path(tmp) / "probe.so")], capture_output=True)
            if proc.returncode == 0:
                flags = CFLAGS + NATIVE_FLAGS
        _FLAGS[cc] = flags
    return flags


def _cpu() -> str:
    """This CPU's model and feature flags (Linux ``/proc/cpuinfo``), else what
    :mod:`platform` says: part of a ``-march=native`` build's key."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            keep = [ln.strip() for ln in fh
                    if ln.startswith(("model name", "flags", "Features", "CPU part"))]
        return "|".join(dict.fromkeys(keep))  # once per distinct line
    except OSError:
        return f"{platform.machine()}|{platform.processor()}"


def _key(fn: ca.Function, cc: str) -> str:
    flags = cflags(cc)
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    h.update(f"|casadi {ca.__version__}|{cc} {' '.join(flags)}".encode())
    if NATIVE_FLAGS[0] in flags:
        h.update(_cpu().encode())
    return h.hexdigest()[:24]


def compile_function(fn: ca.Function, what: str) -> ca.Function:
    """``fn`` as native code (cached), or ``fn`` itself when there is no compiler.

    Args:
        fn: An SX function (its name is a C identifier).
        what: What it computes, for the one-line build message.

    Raises:
        HybridQPError: the compiler failed (its message is included).
    """
    cc = compiler()
    if cc is None:
        return fn
    key = _key(fn, cc)
    loaded = _LOADED.get(key)
    if loaded is not None:
        return loaded
    root = cache_dir()
    lib = root / f"{fn.name()}_{key}.so"
    if not lib.exists():
        root.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(dir=root, prefix=".build-") as tmp:
            src = f"{fn.name()}.c"
            gen = ca.CodeGenerator(src, {"with_header": False})
            gen.add(fn)
            gen.generate(tmp + "/")
            out = Path(tmp) / "lib.so"
            proc = subprocess.run([cc, *cflags(cc), str(Path(tmp) / src), "-o", str(out),
                                   "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise HybridQPError(f"compiling the generated {what} with {cc} failed: "
                                    + (proc.stderr.strip() or proc.stdout.strip())[-2000:])
            os.replace(out, lib)  # atomic: other processes see the whole library or none
        print(f"hybrid_qp: compiled the generated {what} ({fn.name()}) in "
              f"{time.perf_counter() - t0:.1f} s into {lib}", file=sys.stderr)
    loaded = ca.external(fn.name(), str(lib))
    _LOADED[key] = loaded
    return loaded


class Buffered:
    """Evaluate a CasADi function on preallocated arrays.

    Args:
        fn: The function (SX, or a loaded external one); its inputs and outputs dense.

    Call with one array per input (any shape with the input's number of entries,
    column-major); returns one array per output of the output's shape. The returned arrays
    are **views of the buffers**: the next call overwrites them (copy what you keep).
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._in = [np.zeros(fn.numel_in(k)) for k in range(fn.n_in())]
        self._out = [np.zeros(fn.numel_out(k)) for k in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        for k, a in enumerate(self._in):
            self._buf.set_arg(k, memoryview(a))  # type: ignore[call-arg, arg-type]
        for k, a in enumerate(self._out):
            self._buf.set_res(k, memoryview(a))  # type: ignore[call-arg, arg-type]
        self._views = [a.reshape((fn.size1_out(k), fn.size2_out(k)), order="F")
                       for k, a in enumerate(self._out)]

    @property
    def inputs(self) -> list[np.ndarray]:
        """The flat (column-major) input buffers: write an input in place, then
        :meth:`evaluate`."""
        return self._in

    @property
    def outputs(self) -> list[np.ndarray]:
        """The flat output buffers, overwritten by each evaluation."""
        return self._out

    def evaluate(self) -> None:
        """Evaluate on the input buffers as they are (into the output buffers)."""
        self._eval()

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for buf, a in zip(self._in, args):
            # the array method, not np.ravel: a ~1 us dispatch per input on the hot path
            buf[:] = a.ravel(order="F") if type(a) is np.ndarray else np.ravel(a, order="F")
        self._eval()
        return self._views
