"""The method registry: backends declare themselves, the registry checks, the import waits.

A backend package (``solvers.*`` in this distribution, or any third-party package) publishes a
:class:`MethodSpec` through the ``mssbcr.solvers`` entry-point group::

    [project.entry-points."mssbcr.solvers"]
    greedy = "solvers.heuristics.specs:GREEDY"

The module named there must be light (it imports nothing heavy); the spec's ``target`` names the callable
that does the work, imported only when that method is solved. The callable has the signature::

    run(instance: Instance, *, time_limit: float | None, seed: int, **params) -> Outcome

:mod:`mssbcr` itself never imports a backend.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

from .exceptions import MissingDependencyError, UnknownMethodError, error_message
from .solution import Solution
from .status import Status

ENTRY_POINT_GROUP = "mssbcr.solvers"


@dataclass
class Outcome:
    """What a backend returns to :func:`mssbcr.solve`, which checks every number in it.

    - ``solution``: ``None`` only with status ``NO_SOLUTION``.
    - ``objective``: the reward the backend believes its solution has (checked against the checker).
    - ``bound``: a valid upper bound on the optimum, if the backend proves one.
    - ``incumbents``: ``(seconds since start, reward)`` for each improving solution (anytime methods).
    - ``stats``: the method's own statistics (JSON-serialisable values).
    - ``pool``: other good solutions, best first, that a following stage of a pipeline may start from
      (:class:`mssbcr.compose.Stage` ``starts``); not checked, not reported.
    """

    solution: Solution | None
    status: Status = Status.FEASIBLE
    objective: float | None = None
    bound: float | None = None
    incumbents: list[tuple[float, float]] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    pool: list[Solution] = field(default_factory=list)


@dataclass(frozen=True)
class MethodSpec:
    """Declaration of one method.

    - ``name``: the ``method=`` string.
    - ``target``: ``"module:attribute"`` of the backend callable (imported lazily).
    - ``description``: one line for ``mssbcr methods``.
    - ``requires``: top-level modules the backend imports (checked with ``importlib.util.find_spec``,
      without importing them).
    - ``extra``: the pip extra that installs ``requires``.
    - ``exact``: the method proves bounds (status OPTIMAL possible).
    - ``anytime``: the method improves with time and honours ``time_limit``.
    - ``accepts_initial``: the backend accepts an ``initial=Solution`` parameter (warm start / refinement).
    - ``scalable``: the backend works without the dense distance matrix (instances above
      :data:`mssbcr.instance.DENSE_LIMIT` locations); :func:`mssbcr.solve` refuses the others on such
      instances at once, naming the limit and the methods that scale.
    - ``warmup``: ``"module:function"`` (imported lazily, like ``target``) or a callable taking no arguments
      that compiles or loads what the backend's first call would otherwise pay for (numba specialisations,
      weights). :func:`mssbcr.solve` runs it once per process, before its clock starts (see
      :meth:`warm_up`).
    - ``tier``: ``"module:function"`` (or a callable) taking the ``(params, instance)`` of a call about to run
      and returning whether the call runs in a light tier with nothing to warm up (small instances in plain
      Python instead of compiled kernels: :mod:`solvers.routing.jit`); :func:`mssbcr.solve` asks it before
      every call, before its clock starts, and then skips the warm-up.
    """

    name: str
    target: str
    description: str
    requires: tuple[str, ...] = ()
    extra: str | None = None
    exact: bool = False
    anytime: bool = False
    accepts_initial: bool = False
    scalable: bool = False
    warmup: str | Callable[[], object] | None = None
    tier: str | Callable[[Any, Any], bool] | None = None

    @classmethod
    def in_package(
        cls,
        package: str,
        name: str,
        description: str,
        *,
        module: str | None = None,
        attr: str = "run",
        warmup: str | None = None,
        **fields: Any,
    ) -> MethodSpec:
        """The spec of method ``name`` laid out as a backend package lays out its methods: the callable
        ``<package>.<module>:<attr>`` (``module``: the method's name unless given) and the warm-up ``warmup``,
        by default ``<package>.warmup:<name>``; ``fields``: the other attributes."""
        target = f"{package}.{module or name}:{attr}"
        return cls(name, target, description, warmup=warmup or f"{package}.warmup:{name}", **fields)

    def missing(self) -> list[str]:
        """Required modules that are not installed."""
        out = []
        for mod in self.requires:
            try:
                found = importlib.util.find_spec(mod) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                out.append(mod)
        return out

    @property
    def available(self) -> bool:
        return not self.missing()

    def load(self) -> Callable[..., Outcome]:
        """Import and return the backend callable; raises :class:`MissingDependencyError` if unavailable."""
        missing = self.missing()
        if missing:
            hint = f"pip install 'mssbcr[{self.extra}]'" if self.extra else "pip install " + " ".join(missing)
            raise MissingDependencyError(
                f"method {self.name!r} needs {', '.join(missing)}, which is not installed; install it with {hint}"
            )
        return _import_target(self.target)

    def light(self, params: Mapping[str, Any], instance: Any) -> bool:
        """Whether the call about to run (``params``, ``instance``) runs in the light tier (see :attr:`tier`):
        then there is nothing to warm up. A failing ``tier`` function counts as ``False``."""
        if self.tier is None:
            return False
        try:
            fn = _import_target(self.tier) if isinstance(self.tier, str) else self.tier
            return bool(fn(dict(params), instance))
        except Exception:  # a tier only saves time; the warm-up and the solve go on as without it
            return False

    def warm_up(self, params: Mapping[str, Any] | None = None, instance: Any = None) -> float | None:
        """Run :attr:`warmup` if this process has not run it yet; returns the seconds it took, or ``None``
        when there is none or it already ran (also in another thread, which this call then waits for).

        Specs naming the same warm-up share one run. A warm-up that fails is reported as a
        ``RuntimeWarning`` once and not retried: the solve itself goes on (and shows any real error).

        ``params`` and ``instance`` (those of the call about to run): a warm-up function that takes them
        (``fn(params, instance)``) compiles only what that call can reach, once per process for each set of
        parameters and kind of instance (dense matrix or not); a warm-up without them (``fn()``) compiles
        everything its method could reach, and covers every call after it.
        """
        if self.warmup is None:
            return None
        fn = None if params is None else _call_warm_up(self.warmup)
        key: object = self.warmup
        if fn is not None and params is not None:
            key = (
                self.warmup,
                repr(sorted(params.items(), key=lambda kv: kv[0])),
                bool(getattr(instance, "dense", True)),
            )
        with _WARM_LOCK:
            if key in _WARMED or self.warmup in _WARMED:
                return None
            t0 = time.perf_counter()
            try:
                if fn is not None:
                    fn(dict(params or {}), instance)
                else:
                    plain = _import_target(self.warmup) if isinstance(self.warmup, str) else self.warmup
                    plain()
            except Exception as exc:  # a warm-up only saves time; it must never be what breaks a solve
                warnings.warn(
                    f"warm-up of method {self.name!r} ({key!r}) failed: {error_message(exc)}",
                    RuntimeWarning,
                    stacklevel=2,
                )
            seconds = time.perf_counter() - t0
            _WARMED[key] = seconds
            return seconds


def _call_warm_up(warmup: str | Callable[..., object]) -> Callable[..., object] | None:
    """The warm-up function if it takes the call's ``(params, instance)``, else ``None`` (or if it cannot be
    imported: :meth:`MethodSpec.warm_up` then reports that)."""
    try:
        fn = _import_target(warmup) if isinstance(warmup, str) else warmup
        return fn if list(inspect.signature(fn).parameters)[:2] == ["params", "instance"] else None
    except (ImportError, AttributeError, TypeError, ValueError):
        return None


def _import_target(target: str) -> Any:
    """The attribute named by ``"module:attribute"``."""
    module_name, _, attr = target.partition(":")
    module = importlib.import_module(module_name)
    return getattr(module, attr)


#: Warm-ups done in this process (key: the spec's ``warmup``) and the seconds each took.
_WARMED: dict[object, float] = {}
_WARM_LOCK = threading.RLock()


_REGISTRY: dict[str, MethodSpec] | None = None
_MANUAL: dict[str, MethodSpec] = {}


def _load_entry_points() -> dict[str, MethodSpec]:
    found: dict[str, MethodSpec] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            spec = ep.load()
        except (ImportError, AttributeError) as exc:
            warnings.warn(f"method {ep.name!r} ({ep.value}) could not be loaded: {exc}", RuntimeWarning, stacklevel=2)
            continue
        if not isinstance(spec, MethodSpec):
            raise TypeError(f"entry point {ep.name!r} ({ep.value}) does not give a MethodSpec")
        found[spec.name] = spec
    return found


def refresh() -> None:
    """Forget the cached entry points (after installing a backend in a running interpreter)."""
    global _REGISTRY
    _REGISTRY = None


def register(spec: MethodSpec) -> None:
    """Register a method programmatically (it shadows an entry point of the same name)."""
    _MANUAL[spec.name] = spec


def unregister(name: str) -> None:
    """Remove a programmatically registered method."""
    _MANUAL.pop(name, None)


def manual_specs() -> dict[str, MethodSpec]:
    """The methods registered with :func:`register` (a copy): what a worker process must register again to
    see what its parent sees (entry points it finds by itself)."""
    return dict(_MANUAL)


def all_specs() -> Mapping[str, MethodSpec]:
    """Every registered method, installed or not, sorted by name."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = _load_entry_points()
    merged = {**_REGISTRY, **_MANUAL}
    return dict(sorted(merged.items()))


def get(name: str) -> MethodSpec:
    """The spec registered as ``name``; :class:`UnknownMethodError` lists what is available."""
    specs = all_specs()
    if not isinstance(name, str) or name not in specs:
        listing = (
            ", ".join(n if s.available else f"{n} (needs mssbcr[{s.extra}])" for n, s in specs.items())
            or "none (is mssbcr installed with pip?)"
        )
        raise UnknownMethodError(f"unknown method {name!r}; available methods: {listing}")
    return specs[name]


def methods() -> dict[str, str]:
    """``{name: one-line description}`` for every registered method (missing extras are marked)."""
    out = {}
    for name, spec in all_specs().items():
        desc = spec.description
        if not spec.available:
            desc += f" [not installed: pip install 'mssbcr[{spec.extra}]']"
        out[name] = desc
    return out
