"""The compiled backend: CasADi functions generated to C, built with the machine's C compiler.

``compile_functions`` writes C with CasADi's own code generator (each
function together with its Jacobian, so integrators and Newton solvers get
compiled derivatives too), compiles it into a shared library cached under a
name that carries the hash of everything that determines the binary (the C
source, the compiler command and its version, the machine), and loads it
with ``casadi.external``. A library is only ever loaded after its metadata
has been checked: a stale one (its source hash differs from what was asked
for) or one built for another machine is refused with a clear error. Without
a C compiler the plain CasADi functions are returned with a warning.

``BufferedFunction`` calls a function through ``Function.buffer()`` with
preallocated arrays: no conversion on the way in or out, which is what makes
a single call cost well under a microsecond.

``compile_batch`` is the fast path for many states at once: it compiles one
function together with a small C loop over a batch, split across threads
with OpenMP, and returns a :class:`BatchFunction` that takes ``(..., n)``
arrays like the numpy backend, with no copies on the way in.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from ..errors import DynagenError, DynagenWarning

__all__ = [
    "CompilerMissingWarning",
    "CompilerError",
    "OpenMPMissingWarning",
    "StaleLibraryError",
    "ForeignLibraryError",
    "cache_dir",
    "find_compiler",
    "resolve_compiler",
    "compile_functions",
    "load_library",
    "check_library",
    "build_library",
    "default_threads",
    "cpu_identity",
    "NATIVE_FLAGS",
    "native_flags",
    "BufferedFunction",
    "openmp_flags",
    "compile_batch",
    "BatchFunction",
]

# CasADi's helpers (casadi_sq, ...) are global functions; in a -fPIC library each call to one goes through
# the PLT and cannot be inlined unless the symbol is hidden (37 such calls in the Delta forward dynamics, a
# fifth of its time). CASADI_SYMBOL_EXPORT keeps the entry points casadi.external needs visible once
# GCC_HASCLASSVISIBILITY is defined. Neither flag changes a single floating-point operation.
CFLAGS = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fvisibility=hidden", "-DGCC_HASCLASSVISIBILITY")


class CompilerMissingWarning(DynagenWarning, UserWarning):
    """No C compiler: the plain CasADi (virtual machine) functions are used instead."""


class CompilerError(DynagenError, RuntimeError):
    """The C compiler asked for (``$CC`` or ``cc=``) does not exist, or a compilation failed."""


class OpenMPMissingWarning(DynagenWarning, UserWarning):
    """The C compiler cannot build OpenMP code: a batch runs on one thread."""


class StaleLibraryError(DynagenError, RuntimeError):
    """A compiled library does not match the functions it is supposed to implement."""


class ForeignLibraryError(DynagenError, RuntimeError):
    """A compiled library was built for another machine or platform."""


def cache_dir() -> Path:
    """Where compiled libraries are kept: ``$DYNAGEN_CACHE`` or ``~/.cache/dynagen``."""
    env = os.environ.get("DYNAGEN_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "dynagen"
    return base


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on the PATH; None if none.

    Raises
    ------
    CompilerError
        If ``$CC`` is set to something that is not an executable. A compiler chosen explicitly is never
        replaced by another one (or by the no-compiler fallback) without a word: the libraries it builds
        would not be the ones asked for.
    """
    env = os.environ.get("CC")
    if env:
        path = shutil.which(env)
        if path is None:
            raise CompilerError(
                f"$CC is set to {env!r}, which is not an executable (looked for it as a path and on the PATH): set CC "
                "to one C compiler command without arguments, as a name on the PATH (cc, gcc, clang) or a path to an "
                "executable, or unset it to use the first of cc, gcc, clang on the PATH")
        return path
    for cand in ("cc", "gcc", "clang"):
        path = shutil.which(cand)
        if path:
            return path
    return None


def resolve_compiler(cc: str | None = None) -> str | None:
    """The compiler a build uses: ``cc`` if given (it must exist), else :func:`find_compiler`'s; None if none.

    Raises
    ------
    CompilerError
        If ``cc`` (or ``$CC``) is not an executable.
    """
    if cc is None:
        return find_compiler()
    path = shutil.which(cc)
    if path is None:
        raise CompilerError(f"the C compiler cc={cc!r} is not an executable (looked for it as a path and on the PATH)")
    return path


@functools.lru_cache(maxsize=None)
def cpu_identity() -> str:
    """The processor a library is built for: its model and the instruction-set extensions it has.

    Part of every library's metadata and hash, because the RODAS4 libraries are built for the CPU they run
    on (:data:`NATIVE_FLAGS`): a cache folder shared by machines of one architecture but different CPUs (a
    home directory on a cluster) keeps one library per CPU, and a library built for another CPU is refused
    (:class:`ForeignLibraryError`) rather than run into an illegal instruction.
    """
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return f"{platform.machine()} {platform.processor()}".strip()
    fields = {}
    for line in info.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key in ("model name", "flags", "Features", "CPU part", "CPU implementer") and key not in fields:
            fields[key] = value.strip()
    features = fields.pop("flags", None) or fields.pop("Features", "")
    model = " ".join(v for v in fields.values() if v) or platform.processor()
    return f"{model} [{hashlib.sha256(features.encode()).hexdigest()[:12]}]"


def _machine() -> dict:
    return {"machine": platform.machine(), "system": platform.system(), "python": sys.implementation.cache_tag,
            "casadi": casadi.__version__, "cpu": cpu_identity()}


#: Flags that build for the processor at hand (its vector units and fused multiply-add). Used for the
#: RODAS4 libraries (``dynagen.backends.rodas``), whose every step is the generated Jacobian and right-hand
#: side: the Delta's Jacobian costs about a third less. Fused multiply-adds round once where a multiply
#: and an add round twice, so those libraries agree with the virtual machine to rounding, not bit for bit;
#: the other libraries keep :data:`CFLAGS` alone.
NATIVE_FLAGS = ("-march=native",)


@functools.lru_cache(maxsize=None)
def native_flags(cc: str) -> tuple:
    """:data:`NATIVE_FLAGS` if ``cc`` accepts them (gcc and clang on x86-64 and arm64 do), else ``()``."""
    with tempfile.TemporaryDirectory() as tmp:
        c_file, so = Path(tmp) / "probe.c", Path(tmp) / "probe.so"
        c_file.write_text("double dynagen_native_probe(double a, double b) { return a * b + 1.0; }\n")
        try:
            res = subprocess.run([cc, *CFLAGS, *NATIVE_FLAGS, "-o", str(so), str(c_file)], capture_output=True,
                                 text=True)
        except OSError:
            return ()
    return NATIVE_FLAGS if res.returncode == 0 else ()


@functools.lru_cache(maxsize=None)
def _compiler_version(cc: str) -> str:
    out = subprocess.run([cc, "--version"], capture_output=True, text=True)
    if out.returncode == 0 and out.stdout:
        return out.stdout.splitlines()[0]
    return f"unknown (`{cc} --version` exited with code {out.returncode})"


def _output(res) -> str:
    """A failed command's stderr and stdout (the last 2000 characters of each), for an error message."""
    parts = [f"{name}:\n{text[-2000:].rstrip()}" for name, text in (("stderr", res.stderr), ("stdout", res.stdout))
             if text and text.strip()]
    return "\n".join(parts) if parts else "it printed nothing on stderr or stdout"


def _generate_c(functions, name: str, with_jacobians: bool) -> str:
    cg = casadi.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double", "verbose": False})
    for fn in functions:
        cg.add(fn)
        if with_jacobians:
            # casadi.external finds a function's Jacobian by the symbol name jac_<name>.
            cg.add(fn.jacobian())
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


@dataclass(frozen=True)
class _Meta:
    name: str
    source_hash: str
    machine: dict
    compiler: str
    flags: tuple
    functions: tuple


def load_library(so_path: Path, source_hash: str, names) -> dict:
    """Load the functions ``names`` from a compiled library after checking its metadata.

    Raises
    ------
    StaleLibraryError
        If the library was built from another source (``source_hash`` differs).
    ForeignLibraryError
        If it was built for another machine, platform, Python or CasADi version.
    """
    check_library(so_path, source_hash, names)
    return {n: casadi.external(n, str(so_path)) for n in names}


def check_library(so_path, source_hash: str, names) -> None:
    """Check a compiled library's metadata before it is loaded (the checks of :func:`load_library`).

    For loaders other than ``casadi.external`` (the RODAS4 driver loads through ctypes).

    Raises
    ------
    StaleLibraryError, ForeignLibraryError
        As :func:`load_library`.
    """
    so_path = Path(so_path)
    meta_path = so_path.with_suffix(".json")
    if not meta_path.exists():
        raise StaleLibraryError(f"{so_path} has no metadata ({meta_path.name}); rebuild it")
    meta = json.loads(meta_path.read_text())
    if meta["source_hash"] != source_hash:
        raise StaleLibraryError(
            f"{so_path.name} was built from source {meta['source_hash'][:12]}, but the functions now "
            f"generate {source_hash[:12]}: it is stale; rebuild it (compile_functions does so automatically)"
        )
    here = _machine()
    if meta["machine"] != here:
        raise ForeignLibraryError(f"{so_path.name} was built for {meta['machine']}, this machine is {here}")
    missing = [n for n in names if n not in meta["functions"]]
    if missing:
        raise StaleLibraryError(f"{so_path.name} does not contain {missing}")


def compile_functions(functions, name: str, *, directory: Path | None = None, with_jacobians: bool = True,
                      cc: str | None = None, verbose: bool = False) -> dict:
    """Compile CasADi functions to one shared library (cached by hash) and load them.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Functions to compile; their names become the C symbols.
    name : str
        Library base name.
    directory : Path, optional
        Cache folder (default :func:`cache_dir`).
    with_jacobians : bool
        Also compile each function's Jacobian (used by integrators and AD through the external).
    cc : str, optional
        C compiler (default :func:`find_compiler`).

    Returns
    -------
    dict of str to casadi.Function
        The compiled functions by name, or the original functions (with a
        :class:`CompilerMissingWarning`) when no C compiler is available.

    Raises
    ------
    CompilerError
        If the compiler asked for (``cc`` or ``$CC``) does not exist, or the compilation fails.
    """
    functions = list(functions)
    names = [f.name() for f in functions]
    cc = resolve_compiler(cc)
    if cc is None:
        warnings.warn(f"no C compiler found (none of cc, gcc, clang on the PATH, and $CC unset): {name} runs on "
                      "CasADi's virtual machine",
                      CompilerMissingWarning, stacklevel=2)
        return dict(zip(names, functions))
    so, key = build_library_for(lambda: _generate_c(functions, name, with_jacobians),
                                [*(f.serialize() for f in functions), f"with_jacobians={with_jacobians}"],
                                name, names, CFLAGS, cc, directory, verbose)
    return load_library(so, key, names)


def build_library(source: str, name: str, names, flags: tuple, cc: str, directory=None, verbose: bool = False):
    """Compile C ``source`` into ``<name>_<hash>.so`` in the cache unless that library exists.

    The hash covers the source, the compiler and its version, every flag and the machine,
    so a library built with other flags (e.g. without OpenMP) is never mistaken for this one.

    Parameters
    ----------
    source : str
        One C translation unit.
    name : str
        Library base name.
    names : sequence of str
        The entry points it exports (recorded in its metadata and checked on load).
    flags : tuple of str
        Compiler flags (e.g. :data:`CFLAGS`).
    cc : str
        C compiler command.
    directory : Path, optional
        Cache folder (default :func:`cache_dir`).
    verbose : bool
        Print the compiler command.

    Returns
    -------
    (Path, str)
        The library's path and the hash to check it against.

    Raises
    ------
    CompilerError
        If the compiler fails, with its command, its exit code and what it printed.
    """
    compiler = _compiler_version(cc)
    key = hashlib.sha256("\0".join([source, compiler, " ".join(flags), json.dumps(_machine(), sort_keys=True)])
                         .encode()).hexdigest()
    directory = Path(directory) if directory is not None else cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    so = directory / f"{name}_{key[:16]}.so"
    if not (so.exists() and so.with_suffix(".json").exists()):
        c_file = so.with_suffix(".c")
        # Every file is written under a name of this process and thread and renamed into place, so that two
        # processes building one library at once (two Dask workers on one machine) never read a half-written
        # source, library or metadata file of the other.
        tag = f"{os.getpid()}.{threading.get_ident()}"
        tmp_c = so.with_name(f".{so.stem}.{tag}.c")
        tmp_c.write_text(source)
        tmp_so = so.with_name(f".{so.name}.{tag}.tmp")
        cmd = [cc, *flags, "-o", str(tmp_so), str(tmp_c), "-lm"]
        if verbose:
            print(" ".join(cmd), flush=True)
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            os.replace(tmp_c, c_file)
            raise CompilerError(f"compiling {c_file} failed: `{' '.join(cmd)}` could not be run: {exc}") from exc
        if res.returncode != 0:
            tmp_so.unlink(missing_ok=True)
            os.replace(tmp_c, c_file)
            raise CompilerError(f"compiling {c_file} failed: `{' '.join(cmd)}` exited with code {res.returncode}; "
                                f"{_output(res)}")
        os.replace(tmp_c, c_file)
        os.replace(tmp_so, so)
        meta = _Meta(name, key, _machine(), compiler, tuple(flags), tuple(names))
        tmp_meta = so.with_name(f".{so.stem}.{tag}.json")
        tmp_meta.write_text(json.dumps(meta.__dict__, indent=1, sort_keys=True))
        os.replace(tmp_meta, so.with_suffix(".json"))
    return so, key


@functools.lru_cache(maxsize=None)
def _generator_hash() -> str:
    """Hash of the code that writes the C sources: this module, the RODAS4 module and its C driver."""
    here = Path(__file__).parent
    h = hashlib.sha256()
    for rel in ("compiled.py", "rodas.py", "csrc/rodas4.c"):
        h.update((here / rel).read_bytes())
    return h.hexdigest()


def build_library_for(make_source, inputs, name: str, names, flags: tuple, cc: str, directory=None,
                      verbose: bool = False):
    """:func:`build_library` for a source that takes time to write: ``make_source()`` only runs when no library
    was built before from the same ``inputs``.

    Generating C from a CasADi graph (and the Jacobians and common subexpressions it takes) costs tens of
    milliseconds per function, every time a process builds it, cached library or not. ``inputs`` are strings
    that determine the source completely (the serialized functions and every option of their generation);
    with the code that writes the source, the compiler, its flags and the machine they key an index file that
    names the library built from them. A miss, or an index whose library is gone, generates the source and
    goes through :func:`build_library`, which keys the library on the source itself as before.

    Returns
    -------
    (Path, str)
        As :func:`build_library`: the library and the source hash to check it against.
    """
    compiler = _compiler_version(cc)
    fingerprint = hashlib.sha256("\0".join([*inputs, _generator_hash(), name, " ".join(names), compiler,
                                            " ".join(flags), json.dumps(_machine(), sort_keys=True)])
                                 .encode()).hexdigest()
    directory = Path(directory) if directory is not None else cache_dir()
    index = directory / f"{name}_{fingerprint[:16]}.index"
    try:
        data = json.loads(index.read_text())
        so = directory / data["library"]
        if data["inputs"] == fingerprint and so.exists() and so.with_suffix(".json").exists():
            return so, data["source_hash"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    so, key = build_library(make_source(), name, names, flags, cc, directory, verbose)
    tmp = index.with_name(f".{index.name}.{os.getpid()}.{threading.get_ident()}")
    tmp.write_text(json.dumps({"inputs": fingerprint, "library": so.name, "source_hash": key}, indent=1,
                              sort_keys=True))
    os.replace(tmp, index)
    return so, key


def _require_dense(fn: casadi.Function) -> None:
    """Buffers and batch loops address every entry: refuse sparse inputs or outputs by name."""
    for i in range(fn.n_in()):
        if not fn.sparsity_in(i).is_dense():
            raise ValueError(f"input {fn.name_in(i)} of {fn.name()} is sparse; densify it first")
    for i in range(fn.n_out()):
        if not fn.sparsity_out(i).is_dense():
            raise ValueError(f"output {fn.name_out(i)} of {fn.name()} is sparse; densify it first")


class BufferedFunction:
    """Call a ``casadi.Function`` through ``Function.buffer()`` with preallocated arrays.

    Inputs are copied into fixed numpy buffers and the outputs are read from
    fixed buffers, so no DM conversion happens. All inputs and outputs must
    be dense. Matrix outputs are column-major in the buffer; :meth:`__call__`
    returns them reshaped to ``(rows, cols)`` (a view on the buffer: copy it to keep it).

    Parameters
    ----------
    fn : casadi.Function
    fixed : dict of int to array_like, optional
        Inputs set once (e.g. the parameter vector); they are skipped in calls.
    """

    def __init__(self, fn: casadi.Function, fixed=None):
        self.fn = fn
        fixed = fixed or {}
        _require_dense(fn)
        self._buf, self._trigger = fn.buffer()
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(r))
        for i, v in fixed.items():
            self.inputs[i][:] = np.asarray(v, dtype=float).ravel(order="F")
        self._free = [i for i in range(fn.n_in()) if i not in fixed]
        self._shapes = [fn.size_out(i) for i in range(fn.n_out())]
        self._views = [r if s[1] == 1 else r.reshape(s, order="F") for r, s in zip(self.outputs, self._shapes)]
        self.call = self._make_call()

    def _make_call(self):
        """A closure over the buffers: the fastest way to copy the free inputs, trigger and return."""
        bufs = [self.inputs[i] for i in self._free]
        trig = self._trigger
        out = self._views[0] if len(self._views) == 1 else tuple(self._views)
        # Unrolled for the common arities: a Python loop and zip cost more than the evaluation itself.
        if len(bufs) == 1:
            (b0,) = bufs

            def call(a0):
                b0[:] = a0
                trig()
                return out
        elif len(bufs) == 2:
            b0, b1 = bufs

            def call(a0, a1):
                b0[:] = a0
                b1[:] = a1
                trig()
                return out
        elif len(bufs) == 3:
            b0, b1, b2 = bufs

            def call(a0, a1, a2):
                b0[:] = a0
                b1[:] = a1
                b2[:] = a2
                trig()
                return out
        else:
            def call(*args):
                for b, a in zip(bufs, args):
                    b[:] = a
                trig()
                return out
        # The trigger writes into CasADi's buffer object, which it does not own: a call kept after its
        # BufferedFunction (``BufferedFunction(fn).call``) must keep the buffer alive, or it writes freed memory.
        call.buffer = (self._buf, self.inputs, self.outputs)
        return call

    def __call__(self, *args):
        """Evaluate with the free inputs in order; returns the first output (or a tuple of all).

        ``self.call`` is the same without the method dispatch (the one to use in a hot loop).
        """
        return self.call(*args)

    def trigger(self):
        """Evaluate with whatever is in :attr:`inputs` (the zero-copy path: write the inputs in place)."""
        self._trigger()


# --------------------------------------------------------------------------- batches on several threads
# The loop around the CasADi-generated function. CasADi's own ``map(n, "openmp", k)`` generates a loop too,
# but it hands the threads neighbouring slices of one work array and one pointer array, which they rewrite on
# every state, so cache lines bounce between the cores: on the Delta forward dynamics two threads gained 1.4x
# that way and gain 2.0x with this loop. Here each thread allocates its own work arrays (padded, so no cache
# line is shared) and only reads the shared inputs. Plain str.format rather than a jinja template: the runtime never
# imports jinja2 (STYLE.md item 7).
_BATCH_C = """
/* dynagen: evaluate {fn} at each of n points, split across n_threads OpenMP threads.
   Input j of point k is arg[j] + k*arg_step[j] (step 0: one value shared by every point); likewise res. */
#include <stdlib.h>
CASADI_SYMBOL_EXPORT int {fn}_batch(long long n, int n_threads, const casadi_real** arg, const long long* arg_step,
                                    casadi_real** res, const long long* res_step) {{
  int flag = 0;
  long long chunk = n / (16 * (long long) n_threads) + 1;
  #pragma omp parallel num_threads(n_threads) reduction(||:flag)
  {{
    /* 8 spare elements either side keep one thread's arrays off another's cache lines. */
    const casadi_real** a = (const casadi_real**) malloc(({sz_arg} + 16) * sizeof(casadi_real*));
    casadi_real** r = (casadi_real**) malloc(({sz_res} + 16) * sizeof(casadi_real*));
    casadi_int* iw = (casadi_int*) malloc(({sz_iw} + 16) * sizeof(casadi_int));
    casadi_real* w = (casadi_real*) malloc(({sz_w} + 16) * sizeof(casadi_real));
    long long k;
    int j, mem, ok = a && r && iw && w;
    #pragma omp critical(dynagen_{fn}_checkout)
    mem = {fn}_checkout();
    if (mem < 0) ok = 0;
    /* Sixteen blocks per thread, handed out on demand: a thread whose core is busy with another
       process takes fewer blocks instead of holding up the whole batch. */
    #pragma omp for schedule(dynamic, chunk)
    for (k = 0; k < n; ++k) {{
      if (!ok) continue;
      for (j = 0; j < {n_in}; ++j) a[8 + j] = arg[j] + k * arg_step[j];
      for (j = 0; j < {n_out}; ++j) r[8 + j] = res[j] + k * res_step[j];
      if ({fn}(a + 8, r + 8, iw + 8, w + 8, mem)) flag = 1;
    }}
    #pragma omp critical(dynagen_{fn}_checkout)
    if (mem >= 0) {fn}_release(mem);
    if (!ok) flag = 1;
    free(a); free(r); free(iw); free(w);
  }}
  return flag;
}}
"""

_OPENMP_PROBE = """
#include <omp.h>
__attribute__((visibility("default"))) int dynagen_openmp_probe(void) {
  int n = 0;
  #pragma omp parallel num_threads(2) reduction(+:n)
  n += 1;
  return n;
}
"""


@functools.lru_cache(maxsize=None)
def openmp_flags(cc: str | None = None) -> tuple | None:
    """The extra flags with which ``cc`` builds OpenMP code, or None if it cannot.

    The probe compiles a shared library with ``-fopenmp``, loads it and runs a
    two-thread parallel region, so a compiler that accepts the flag but has no
    runtime library to link (Apple's clang, a gcc without libgomp) counts as
    unable. The answer is cached per compiler.

    Parameters
    ----------
    cc : str, optional
        C compiler (default :func:`find_compiler`).

    Returns
    -------
    tuple of str or None
        ``("-fopenmp",)``, or None when OpenMP is not available.
    """
    cc = resolve_compiler(cc)
    if cc is None:
        return None
    flags = ("-fopenmp",)
    with tempfile.TemporaryDirectory() as tmp:
        c_file, so = Path(tmp) / "probe.c", Path(tmp) / "probe.so"
        c_file.write_text(_OPENMP_PROBE)
        res = subprocess.run([cc, *CFLAGS, *flags, "-o", str(so), str(c_file)], capture_output=True, text=True)
        if res.returncode != 0:
            return None
        try:
            ran = ctypes.CDLL(str(so)).dynagen_openmp_probe()
        except OSError:
            return None
    return flags if ran == 2 else None


def default_threads() -> int:
    """The cores this process may run on (its CPU affinity), the default thread count of the batch paths."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity API (macOS, Windows)
        return os.cpu_count() or 1


def compile_batch(fn: casadi.Function, name: str | None = None, *, threads: int | None = None,
                  directory: Path | None = None, cc: str | None = None, verbose: bool = False) -> "BatchFunction":
    """Compile ``fn`` with a C loop over a batch of points, split across threads with OpenMP.

    The function is generated to C by CasADi as in :func:`compile_functions`
    (without its Jacobian), together with a loop that evaluates it at each
    point of a batch, the threads taking blocks of consecutive points. The
    library is cached by the hash of its source, compiler, flags (``-fopenmp``
    or not) and machine. Each point is evaluated by the same C code as one
    call of the compiled function, so the results do not depend on the number
    of threads, bit for bit.

    Parameters
    ----------
    fn : casadi.Function
        Function with dense inputs and outputs, e.g. ``delta_casadi.forward_dynamics``.
    name : str, optional
        Library base name (default ``<fn name>_batch``).
    threads : int, optional
        Threads per call (default: the cores this process may use); changeable
        later through :attr:`BatchFunction.threads`. ``threads=1`` builds without OpenMP.
    directory : Path, optional
        Cache folder (default :func:`cache_dir`).
    cc : str, optional
        C compiler (default :func:`find_compiler`).
    verbose : bool
        Print the compiler command.

    Returns
    -------
    BatchFunction
        The batched callable. Without OpenMP it runs on one thread (with an
        :class:`OpenMPMissingWarning`); without a C compiler it evaluates
        ``fn.map`` on CasADi's virtual machine (with a :class:`CompilerMissingWarning`).

    Notes
    -----
    libgomp's thread pool does not survive ``fork``: in a process that has
    called a threaded batch, start worker processes with "spawn" or "forkserver".

    Examples
    --------
    One thread here: the example runs inside a test process that may fork later (see the Notes).

    >>> import numpy as np
    >>> import dynagen.generated.ballplate_casadi as bc, dynagen.generated.ballplate_numpy as bn
    >>> fd = compile_batch(bc.forward_dynamics, threads=1)
    >>> x, tau = np.full((4, 8), 0.01), np.zeros((4, 2))
    >>> xdot = fd(x, tau, bn.DEFAULT_PARAMS)  # x (B, 8), tau (B, 2) -> xdot (B, 8)
    >>> xdot.shape, bool(np.allclose(xdot, bn.forward_dynamics(x, tau, bn.DEFAULT_PARAMS), rtol=1e-12, atol=0))
    ((4, 8), True)
    """
    threads = default_threads() if threads is None else int(threads)
    if threads < 1:
        raise ValueError(f"threads must be at least 1, not {threads}")
    name = name or f"{fn.name()}_batch"
    cc = resolve_compiler(cc)
    if cc is None:
        warnings.warn(f"no C compiler found (none of cc, gcc, clang on the PATH, and $CC unset): {name} runs on "
                      "CasADi's virtual machine",
                      CompilerMissingWarning, stacklevel=2)
        return BatchFunction(fn, None, 1)
    omp = openmp_flags(cc) if threads > 1 else ()
    if omp is None:
        warnings.warn(f"{cc} cannot build OpenMP code: {name} runs on one thread instead of {threads}",
                      OpenMPMissingWarning, stacklevel=2)
        omp, threads = (), 1
    def source():
        return _generate_c([fn], name, with_jacobians=False) + _BATCH_C.format(
            fn=fn.name(), n_in=fn.n_in(), n_out=fn.n_out(), sz_arg=fn.sz_arg(), sz_res=fn.sz_res(),
            sz_iw=fn.sz_iw(), sz_w=fn.sz_w())

    so, key = build_library_for(source, [fn.serialize(), "batch"], name, [fn.name(), f"{fn.name()}_batch"],
                                CFLAGS + tuple(omp), cc, directory, verbose)
    check_library(so, key, [fn.name(), f"{fn.name()}_batch"])
    return BatchFunction(fn, so, threads, openmp=bool(omp))


class BatchFunction:
    """A function evaluated at a batch of points by a compiled, threaded C loop (see :func:`compile_batch`).

    Call it like the numpy backend: each argument is either one value of
    shape ``(n_i,)`` shared by every point (e.g. the parameter vector) or a
    batch of shape ``(..., n_i)``; every batched argument has the same leading
    shape ``...``, which the outputs take: ``(..., m)`` for a vector output and
    ``(..., rows, cols)`` for a matrix. Matrix inputs are given flattened column-major,
    ``n_i = rows * cols``. C-contiguous float64 batches are read in place, without a copy.

    Attributes
    ----------
    fn : casadi.Function
        The function evaluated at each point.
    threads : int
        Threads per call; 1 when the library was built without OpenMP.
    openmp : bool
        Whether the library was built with OpenMP.
    path : Path or None
        The shared library (None on the CasADi fallback).
    """

    def __init__(self, fn: casadi.Function, so_path, threads: int, openmp: bool = False):
        _require_dense(fn)
        self.fn = fn
        self.openmp = openmp
        self._threads = threads
        self.path = Path(so_path) if so_path is not None else None
        self._nnz_in = [fn.nnz_in(i) for i in range(fn.n_in())]
        self._nnz_out = [fn.nnz_out(i) for i in range(fn.n_out())]
        self._c = None
        if so_path is not None:
            lib = ctypes.CDLL(str(so_path))
            getattr(lib, f"{fn.name()}_incref")()
            c = getattr(lib, f"{fn.name()}_batch")
            # A plain CDLL call releases the GIL, so other Python threads keep running meanwhile.
            c.argtypes = [ctypes.c_longlong, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                          ctypes.c_void_p]
            c.restype = ctypes.c_int
            self._lib, self._c = lib, c
            self._res_step = (ctypes.c_longlong * fn.n_out())(*self._nnz_out)

    @property
    def threads(self) -> int:
        """Threads per call; setting it on a library built without OpenMP leaves it at 1."""
        return self._threads

    @threads.setter
    def threads(self, value: int):
        value = int(value)
        if value < 1:
            raise ValueError(f"threads must be at least 1, not {value}")
        self._threads = value if self.openmp else 1

    def _inputs(self, args):
        if len(args) != len(self._nnz_in):
            raise TypeError(f"{self.fn.name()} takes {len(self._nnz_in)} arguments, got {len(args)}")
        arrays, shape = [], None
        for i, (a, n) in enumerate(zip(args, self._nnz_in)):
            a = np.ascontiguousarray(a, dtype=float)
            if a.ndim == 0 and n == 1:
                a = a.reshape(1)
            if a.ndim == 0 or a.shape[-1] != n:
                raise ValueError(f"{self.fn.name_in(i)} of {self.fn.name()} must have shape (..., {n}), "
                                 f"not {a.shape}")
            if a.ndim > 1:
                if shape is not None and a.shape[:-1] != shape:
                    raise ValueError(f"{self.fn.name_in(i)} has batch shape {a.shape[:-1]}, "
                                     f"an earlier argument {shape}")
                shape = a.shape[:-1]
            arrays.append(a)
        return arrays, (1,) if shape is None else shape

    def __call__(self, *args, out=None):
        """Evaluate at every point of the batch.

        Parameters
        ----------
        *args : array_like
            The inputs in the function's order, each ``(n_i,)`` (shared) or ``(..., n_i)`` (one per point).
        out : ndarray or tuple of ndarray, optional
            C-contiguous float64 arrays of shape ``(..., m_j)`` to write the outputs into
            (``m_j = rows * cols``, column-major), e.g. to reuse them in a loop.

        Returns
        -------
        ndarray or tuple of ndarray
            The outputs, ``(..., m)`` or ``(..., rows, cols)``; a tuple when there are several.
        """
        arrays, shape = self._inputs(args)
        n = int(np.prod(shape))
        if out is None:
            outs = [np.empty(shape + (m,)) for m in self._nnz_out]
        else:
            outs = list(out) if isinstance(out, (tuple, list)) else [out]
            for j, (o, m) in enumerate(zip(outs, self._nnz_out)):
                if (not isinstance(o, np.ndarray) or o.dtype != np.float64 or not o.flags.c_contiguous
                        or o.shape != shape + (m,)):
                    raise ValueError(f"out[{j}] must be a C-contiguous float64 array of shape {shape + (m,)}")
            if len(outs) != len(self._nnz_out):
                raise ValueError(f"out needs {len(self._nnz_out)} arrays, got {len(outs)}")
        if n == 0:
            pass
        elif self._c is None:
            self._casadi(arrays, outs, n)
        else:
            # Pointer tables built per call, not kept on self, so two Python threads may call at once.
            arg = (ctypes.c_void_p * len(arrays))(*[a.ctypes.data for a in arrays])
            arg_step = (ctypes.c_longlong * len(arrays))(*[0 if a.ndim == 1 else a.shape[-1] for a in arrays])
            res = (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])
            if self._c(n, self._threads, arg, arg_step, res, self._res_step):
                raise RuntimeError(f"{self.fn.name()}_batch failed (out of memory, or the function reported an error)")
        views = []
        for j, o in enumerate(outs):
            rows, cols = self.fn.size_out(j)
            views.append(o if rows == 1 or cols == 1 else o.reshape(shape + (cols, rows)).swapaxes(-1, -2))
        return views[0] if len(views) == 1 else tuple(views)

    def _casadi(self, arrays, outs, n):
        """The no-compiler fallback: ``fn.map(n)`` on CasADi's virtual machine, same layout."""
        ins = []
        for i, a in enumerate(arrays):
            rows, cols = self.fn.size_in(i)
            reps = 1 if a.ndim == 1 else n
            # Points side by side, each flattened column-major: exactly map's (rows, cols * n) input.
            ins.append(a.reshape(-1).reshape((rows, cols * reps), order="F"))
        res = self.fn.map(n)(*ins)
        res = [res] if len(outs) == 1 else res
        for o, r in zip(outs, res):
            o.reshape(-1)[:] = np.asarray(r).ravel(order="F")
