"""Two tiers for the numba kernels: interpreted for a process's first small calls, compiled for the rest.

Compiling the routing and rollout kernels costs 12-55 s of CPU on an empty numba cache, and even loading them
from the cache costs about 1.5 s a process (numba's import and the cache files); a ⟨5,50⟩ instance then solves
in milliseconds. The same kernels run as plain Python (their ``py_func``, exactly the code numba compiles, so
the same answers) in well under a second on such an instance. So a kernel is a :class:`Kernel`: a proxy that

- runs its Python function while this process is in the *interpreted* tier, which the methods' warm-ups
  (:func:`interpret`, before :func:`mssbcr.solve` starts its clock) choose for small instances
  (:data:`MAX_NODES` nodes at most) during the process's first :data:`BUDGET_CPU_S` CPU seconds;
- otherwise switches the whole process to the *compiled* tier (:func:`compile_all`): every kernel becomes its
  numba dispatcher (with numba's on-disk cache), in every module that holds it, so compiled kernels call each
  other directly, as before. The switch is one-way.

Without a decision (a backend called directly, not through ``solve``) a kernel compiles on its first call, as
it always did. ``MSSBCR_JIT=always`` skips the interpreted tier (benchmarks of the kernels; the test suite's
compiled runs).
"""

from __future__ import annotations

import functools
import os
import sys
import time
from typing import Any

import numpy as np

#: An instance with at most this many nodes may run interpreted (a ⟨5,50⟩ insertion: 0.06 s, GRIP: 0.9 s).
MAX_NODES = 64
#: CPU seconds of this process after which even small instances run compiled (what loading the cache costs).
BUDGET_CPU_S = 2.0
#: An array argument larger than this sends an interpreted process to the compiled tier (a backend called
#: directly on a large instance after small ones, without a decision).
MAX_ELEMENTS = 40_000
#: Environment variable: ``always`` keeps every process in the compiled tier.
ENV_VAR = "MSSBCR_JIT"

_KERNELS: list[Kernel] = []
_STATE: dict[str, Any] = {"compiled": False, "interpreted": False, "since": None}


def _dispatcher(fn: Any) -> Any:
    """``numba.njit(cache=True)(fn)``, or plain ``njit`` where numba finds no place to keep a cache (a read-only
    install and home): the function is then compiled once per process."""
    from numba import njit

    try:
        return njit(cache=True)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return njit(fn)


class Kernel:
    """A kernel in the tier this process is in (see the module docstring); call it like the function."""

    def __init__(self, fn: Any) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self._compiled: Any = None

    def dispatcher(self) -> Any:
        """The numba dispatcher (made on first use; it compiles, or loads from the cache, on its first call)."""
        if self._compiled is None:
            self._compiled = _dispatcher(self.py_func)
        return self._compiled

    @property
    def signatures(self) -> list:
        """The compiled specialisations (none while the process runs interpreted)."""
        return [] if self._compiled is None else list(self._compiled.signatures)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if not _STATE["compiled"]:
            if _STATE["interpreted"] and not any(getattr(a, "size", 0) > MAX_ELEMENTS for a in args):
                with np.errstate(over="ignore"):  # integer wrap-around (the xorshift generators), as compiled
                    return self.py_func(*args, **kwargs)
            compile_all()
        return self.dispatcher()(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<Kernel {self.__module__}.{self.__qualname__}>"


def njit_cached(fn: Any) -> Any:
    """Declare a numba kernel: a :class:`Kernel` (a numba dispatcher once the process is compiled)."""
    if _STATE["compiled"]:
        return _dispatcher(fn)
    kernel = Kernel(fn)
    _KERNELS.append(kernel)
    return kernel


def compile_all() -> None:
    """Put this process in the compiled tier: every :class:`Kernel` in the globals of the loaded ``solvers`` and
    ``mssbcr`` modules (and any other module that imported one) becomes its numba dispatcher."""
    if _STATE["compiled"]:
        return
    _STATE["compiled"], _STATE["interpreted"] = True, False
    for module in list(sys.modules.values()):
        namespace = getattr(module, "__dict__", None)
        if not isinstance(namespace, dict):
            continue
        for name, value in list(namespace.items()):
            if type(value) is Kernel:  # type(), not isinstance(): no __class__ lookups on foreign objects
                namespace[name] = value.dispatcher()


def compiled() -> bool:
    """Whether this process runs the compiled kernels."""
    return bool(_STATE["compiled"])


def interpret(params: Any, instance: Any) -> bool:
    """Decide, before a call (``params``: unused; ``instance``, ``None``: unknown), which tier it runs in;
    ``True``: interpreted, with nothing to warm up (``MethodSpec.tier``, asked by :func:`mssbcr.solve` before
    every call)."""
    if _STATE["compiled"]:
        return False
    now = time.process_time()
    small = (
        instance is not None
        and getattr(instance, "num_nodes", MAX_NODES + 1) <= MAX_NODES
        and os.environ.get(ENV_VAR, "") != "always"
    )
    if small and (_STATE["since"] is None or now - _STATE["since"] < BUDGET_CPU_S):
        if _STATE["since"] is None:
            _STATE["since"] = now
        _STATE["interpreted"] = True
        return True
    compile_all()
    return False


def compiled_tier(params: Any, instance: Any) -> bool:
    """``MethodSpec.tier`` of a method that always runs compiled (the exact solvers, the references): the process
    switches to the compiled tier before the call, whatever an earlier small call chose."""
    compile_all()
    return False


__all__ = [
    "BUDGET_CPU_S",
    "ENV_VAR",
    "MAX_ELEMENTS",
    "MAX_NODES",
    "Kernel",
    "compile_all",
    "compiled",
    "compiled_tier",
    "interpret",
    "njit_cached",
]
