"""GRIP's greedy decoding in numpy: the trained network's forward pass without importing torch.

Importing torch costs a first ``mssbcr solve --method grip`` 2-4 s of its wall time, for a forward pass that
takes milliseconds at the sizes GRIP serves. This module reads a checkpoint's weights straight from the
``torch.save`` zip archive (:func:`read_checkpoint`: a restricted unpickler that knows tensors and storages
only) and runs the same computation as :mod:`solvers.grip.encoder` and :mod:`solvers.grip.policy` in float32
numpy: the encoder (eq. 6-14, masked batch norm in eval mode), the faithful head (eq. 15-17, with the
``unassigned`` column and the ``edge_bias`` term) and the ``feedback`` head's round-based greedy decoding
(twin seeding, rounds over the free nodes, the incremental commitment geometry).

It serves the greedy decodings of the runtime (``samples=0`` on the CPU, :func:`serves`): sampling draws
from torch's generator, whose stream numpy cannot reproduce, so sampled candidates still come from torch.
Batches hold copies of one instance (its symmetries), so no padding is ever needed. The assignments equal
torch's on the instances of ``tests/solvers/grip/test_numpy_forward.py`` (float32 sums may differ in the last
bit; a decision is only affected where two choices tie to that precision).

Shapes as in :mod:`solvers.grip.policy`: ``B`` instances, ``N`` nodes, ``M`` agents, ``d`` = ``embed_dim``.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import math
import pickle
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mssbcr import Instance
from mssbcr.exceptions import FormatError, InvalidParameterError

from .checkpoint import NUMPY, check_format, load_policy, resolve_checkpoint
from .features import instance_features
from .model_config import ModelConfig, default_rounds

#: numpy dtypes of the torch storages a checkpoint may hold.
STORAGES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "ShortStorage": np.int16,
    "CharStorage": np.int8,
    "ByteStorage": np.uint8,
    "BoolStorage": np.bool_,
}

#: Columns of the feedback head's ``z`` (see :class:`solvers.grip.policy.FeedbackHead`).
STATIC = [0, 1, 2, 6]
DYNAMIC = [3, 4, 5, 7]

F32 = np.float32


# ---------------------------------------------------------------------------------------------- weights
def _rebuild_tensor(storage: np.ndarray, offset: int, size: tuple, stride: tuple, *_: Any) -> np.ndarray:
    """``torch._utils._rebuild_tensor_v2`` as a numpy array (a copy)."""
    if not size:
        return np.array(storage[offset])
    item = storage.itemsize
    view = np.lib.stride_tricks.as_strided(storage[offset:], shape=tuple(size), strides=[s * item for s in stride])
    return np.array(view)


def _rebuild_parameter(data: np.ndarray, *_: Any) -> np.ndarray:
    return data


class _Unpickler(pickle.Unpickler):
    """Unpickles a ``torch.save`` archive's ``data.pkl``: dicts, lists, numbers, strings and tensors only."""

    def __init__(self, fh: Any, archive: zipfile.ZipFile, prefix: str, byteorder: str) -> None:
        super().__init__(fh)
        self.archive, self.prefix, self.byteorder = archive, prefix, byteorder
        self.storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor
        if (module, name) == ("torch._utils", "_rebuild_parameter"):
            return _rebuild_parameter
        if module == "torch" and name in STORAGES:
            return name
        raise pickle.UnpicklingError(f"{module}.{name} is not a tensor, storage or plain container")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) >= 3 and pid[0] == "storage" and pid[1] in STORAGES):
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r:.80}")
        key = str(pid[2])
        if key not in self.storages:
            dtype = np.dtype(STORAGES[pid[1]]).newbyteorder("<" if self.byteorder == "little" else ">")
            raw = self.archive.read(f"{self.prefix}/data/{key}")
            self.storages[key] = np.frombuffer(raw, dtype=dtype).astype(dtype.newbyteorder("="))
        return self.storages[key]


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict of ``path`` (see :mod:`solvers.grip.checkpoint`) with numpy arrays for its tensors,
    read without torch; :class:`FormatError` if it is not a ``torch.save`` zip archive of a GRIP checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise InvalidParameterError(f"checkpoint must be an existing file, got {str(path)!r}")
    try:
        with zipfile.ZipFile(path) as archive:
            pkl = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
            if len(pkl) != 1:
                raise FormatError(f"checkpoint {str(path)!r} holds no single data.pkl")
            prefix = pkl[0].split("/")[0]
            names = set(archive.namelist())
            order = f"{prefix}/byteorder"
            byteorder = archive.read(order).decode().strip() if order in names else "little"
            with archive.open(pkl[0]) as fh:
                blob = _Unpickler(fh, archive, prefix, byteorder).load()
    except (zipfile.BadZipFile, pickle.UnpicklingError, KeyError, EOFError, ValueError, TypeError) as exc:
        raise FormatError(f"checkpoint {str(path)!r} is not a readable GRIP checkpoint ({exc})") from exc
    return check_format(path, blob)


@functools.lru_cache(maxsize=64)
def _is_archive(path: str) -> bool:
    return zipfile.is_zipfile(path)


def serves(checkpoint: str | None, device: str, samples: int) -> bool:
    """Whether the numpy forward computes these greedy decodings: on the CPU, without sampled candidates
    (torch's generator draws those), for a checkpoint in ``torch.save``'s zip format (others, and files
    that do not exist, go to torch, which reports them)."""
    if samples or device != "cpu":
        return False
    try:
        p = resolve_checkpoint(checkpoint)
    except InvalidParameterError:
        return False  # torch's path raises the same error
    return p.is_file() and _is_archive(str(p.resolve()))


# ---------------------------------------------------------------------------------------------- network
def _linear(w: dict[str, np.ndarray], name: str, x: np.ndarray) -> np.ndarray:
    y = x @ w[f"{name}.weight"].T
    b = w.get(f"{name}.bias")
    return y if b is None else y + b


def _mlp(w: dict[str, np.ndarray], name: str, x: np.ndarray) -> np.ndarray:
    """``Sequential(Linear, ReLU, Linear)`` named ``name``."""
    return _linear(w, f"{name}.2", np.maximum(_linear(w, f"{name}.0", x), F32(0)))


def _fc(w: dict[str, np.ndarray], name: str, x: np.ndarray) -> np.ndarray:
    """The encoder's FC: one linear layer (``ff_hidden = 0``) or a two-layer ReLU MLP."""
    return _linear(w, name, x) if f"{name}.weight" in w else _mlp(w, name, x)


def _batch_norm(w: dict[str, np.ndarray], name: str, x: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """:class:`~solvers.grip.encoder.MaskedBatchNorm` in eval mode (running statistics; no padding here)."""
    mean, var = w[f"{name}.running_mean"], w[f"{name}.running_var"]
    return (x - mean) / np.sqrt(var + F32(eps)) * w[f"{name}.weight"] + w[f"{name}.bias"]


def _softmax(u: np.ndarray) -> np.ndarray:
    """Softmax over the last axis, computed in ``u``'s own memory (a fresh temporary of the caller's): the same
    values as ``exp(u - max) / sum``, without three more arrays of its size (the attention's ``N x N`` ones)."""
    np.subtract(u, u.max(axis=-1, keepdims=True), out=u)
    np.exp(u, out=u)
    u /= u.sum(axis=-1, keepdims=True)
    return u


def log_softmax(u: np.ndarray) -> np.ndarray:
    """``torch.log_softmax(u, dim=-1)``: ``u - max - log(sum(exp(u - max)))``."""
    shifted = u - u.max(axis=-1, keepdims=True)
    return shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))


def _attention(w: dict[str, np.ndarray], name: str, q: np.ndarray, kv: np.ndarray, heads: int) -> np.ndarray:
    """:class:`~solvers.grip.encoder.MultiHeadAttention` without padding: ``(B, Tq, d), (B, Tk, d) -> (B, Tq, d)``."""
    B, Tq, d = q.shape
    Tk, dh = kv.shape[1], d // heads
    Q = (q @ w[f"{name}.wq.weight"].T).reshape(B, Tq, heads, dh).transpose(0, 2, 1, 3)
    Y = (kv @ w[f"{name}.wy.weight"].T).reshape(B, Tk, heads, dh).transpose(0, 2, 1, 3)
    S = (kv @ w[f"{name}.ws.weight"].T).reshape(B, Tk, heads, dh).transpose(0, 2, 1, 3)
    u = Q @ Y.transpose(0, 1, 3, 2)
    u *= F32(1.0 / math.sqrt(dh))
    t = _softmax(u)  # (B, K, Tq, Tk)
    out = (t @ S).transpose(0, 2, 1, 3).reshape(B, Tq, d)
    return out @ w[f"{name}.wa.weight"].T


def encode(policy: NumpyPolicy, nodes: np.ndarray, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage I (:class:`~solvers.grip.encoder.Encoder`): ``(nodes (B, N, 3), agents (B, M, 7)) -> (h, f)``."""
    w, heads = policy.weights, policy.config.heads
    h = _linear(w, "encoder.node_in", nodes)
    f = _linear(w, "encoder.agent_in", agents)
    for i in range(policy.config.layers):
        p = f"encoder.layers.{i}"
        h_new = _fc(w, f"{p}.fc_n", _batch_norm(w, f"{p}.bn_n", _attention(w, f"{p}.nn_att", h, h, heads) + h))
        f_s = _attention(w, f"{p}.na_att", f, h, heads)
        f_a = _attention(w, f"{p}.aa_att", f, f, heads)
        f_hat = f_s @ w[f"{p}.w_na.weight"].T + f_a @ w[f"{p}.w_aa.weight"].T
        h, f = h_new, _fc(w, f"{p}.fc_a", _batch_norm(w, f"{p}.bn_a", f_hat + f))
    return h, f


@dataclass(frozen=True, eq=False)
class NumpyPolicy:
    """A checkpoint's configuration and its weights as float32 arrays (names of the torch ``state_dict``)."""

    config: ModelConfig
    weights: dict[str, np.ndarray]

    @classmethod
    def of(cls, blob: dict[str, Any]) -> NumpyPolicy:
        weights = {k: np.asarray(v, dtype=F32) for k, v in blob["state_dict"].items()}
        return cls(ModelConfig.from_dict(blob["model_config"]), weights)


def _reach_features(ds: np.ndarray, de: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`solvers.grip.policy.reach_features`: ``(B, N, M, 4)``."""
    z = np.minimum(np.stack([ds / b, de / b, (ds + de) / b], axis=-1), F32(10.0))
    return np.concatenate([z, np.broadcast_to(b[..., None], (*z.shape[:-1], 1))], axis=-1)


def _cdist(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """``torch.cdist(x1, x2)`` as torch computes it: through a matrix product above 25 rows, else directly."""
    if x1.shape[-2] > 25 or x2.shape[-2] > 25:
        n1 = (x1 * x1).sum(axis=-1, keepdims=True)
        n2 = (x2 * x2).sum(axis=-1, keepdims=True)
        a = np.concatenate([x1 * F32(-2), n1, np.ones_like(n1)], axis=-1)
        b = np.concatenate([x2, np.ones_like(n2), n2], axis=-1)
        return np.sqrt(np.maximum(a @ b.transpose(0, 2, 1), F32(1e-30)))
    return np.sqrt(((x1[:, :, None, :] - x2[:, None, :, :]) ** 2).sum(axis=-1))


def independent_logits(policy: NumpyPolicy, nodes: np.ndarray, agents: np.ndarray) -> np.ndarray:
    """A faithful (non-feedback) policy's logits ``(B, N, A)`` (:meth:`~solvers.grip.policy.GripPolicy.logits`)."""
    w, c = policy.weights, policy.config
    h, f = encode(policy, nodes, agents)
    hp = h @ w["w_pn.weight"].T
    score = hp @ (f @ w["w_pa.weight"].T).transpose(0, 2, 1)  # (B, N, M)
    if c.edge_bias:
        xy, s, e = nodes[..., :2], agents[..., 2:4], agents[..., 4:6]
        b = np.maximum(agents[..., 6], F32(0.01))[:, None, :]
        ds = np.sqrt(((xy[:, :, None, :] - s[:, None, :, :]) ** 2).sum(axis=-1))
        de = np.sqrt(((xy[:, :, None, :] - e[:, None, :, :]) ** 2).sum(axis=-1))
        score = score + _mlp(w, "g_edge", _reach_features(ds, de, b))[..., 0]
    u = F32(c.c1) * np.tanh(score)
    if c.unassigned:
        u0 = F32(c.c1) * np.tanh(hp @ w["f_null"])
        u = np.concatenate([u, u0[..., None]], axis=-1)
    return u


class _Decoding:
    """One feedback decoding's state: encoder outputs, geometry, and the per-agent minima of the commitments
    (:func:`solvers.grip.policy._commitment_geometry`, folded in as nodes are committed; minima are exact,
    so this equals a fresh computation)."""

    def __init__(self, policy: NumpyPolicy, nodes: np.ndarray, agents: np.ndarray) -> None:
        w = self.w = policy.weights
        self.c1 = F32(policy.config.c1)
        self.h, self.f = encode(policy, nodes, agents)
        self.hp, self.fp = self.h @ w["w_pn.weight"].T, self.f @ w["w_pa.weight"].T
        xy, s, e = nodes[..., :2], agents[..., 2:4], agents[..., 4:6]
        B, N, M = nodes.shape[0], nodes.shape[1], agents.shape[1]
        self.dnn = _cdist(xy, xy)
        self.dnn[:, np.arange(N), np.arange(N)] = F32(1e4)
        self.ds, self.de = _cdist(xy, s), _cdist(xy, e)
        self.b = np.maximum(agents[..., 6], F32(0.01))
        self.dse = np.sqrt(((s - e) ** 2).sum(axis=-1))
        first = w["feedback_head.g.0.weight"]
        bb = self.b[:, None, :]
        self.static = _reach_features(self.ds, self.de, bb) @ first[:, STATIC].T + w["feedback_head.g.0.bias"]
        self.w_dyn = first[:, DYNAMIC].T
        self.phi = nodes[..., 2]
        self.agents = agents
        self.seen = np.full((B, N), -1, dtype=np.int64)  # commitments folded into ``to_agent``
        self.to_agent = np.full((B, N, M), F32(1e4), dtype=F32)  # min distance to each agent's committed nodes

    def _fold(self, c: np.ndarray) -> None:
        if not ((self.seen < 0) | (self.seen == c)).all():  # not a superset of the last commitments: anew
            self.seen[:] = -1
            self.to_agent[:] = F32(1e4)
        fresh = (self.seen < 0) & (c >= 0)
        for b, k in zip(*np.nonzero(fresh), strict=True):
            a = c[b, k]
            np.minimum(self.to_agent[b, :, a], self.dnn[b, :, k], out=self.to_agent[b, :, a])
        self.seen = c.copy()

    def head(self, c: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The feedback head's logits ``(B, N or K, M + 1)`` given commitments ``c (B, N)`` (``-1`` = none),
        for the nodes ``rows (B, K)`` only when given (:class:`solvers.grip.policy.FeedbackHead`)."""
        w, c1 = self.w, self.c1
        B, N, M = self.ds.shape
        onehot = (c[..., None] == np.arange(M)).astype(F32)  # (B, N, M)
        count = onehot.sum(axis=1)  # (B, M)
        pooled = onehot.transpose(0, 2, 1) @ self.h / np.maximum(count, F32(1.0))[..., None]
        self._fold(c)
        m = np.minimum(self.to_agent, np.minimum(self.ds, self.de))  # (B, N, M)
        near = np.take_along_axis(m, np.maximum(c, 0)[..., None], axis=2)[..., 0]
        length = np.where(count > 0, (onehot * near[..., None]).sum(axis=1), self.dse)
        lr = np.minimum(length / self.b, F32(10.0))
        lc = np.log1p(count)
        upd = np.concatenate([pooled, lr[..., None], lc[..., None], (count > 0).astype(F32)[..., None]], axis=-1)
        f2 = self.fp + _mlp(w, "feedback_head.agent_update", upd)
        hp, static, phi = self.hp, self.static, self.phi
        if rows is not None:
            b = np.arange(B)[:, None]  # whole rows of each batch entry (take_along_axis indexes every element)
            m, hp, static, phi = m[b, rows], hp[b, rows], static[b, rows], phi[b, rows]
            N = rows.shape[1]
        bb = self.b[:, None, :]
        zm = np.minimum(m / bb, F32(10.0))
        zl = np.minimum((length[:, None, :] + F32(2) * m) / bb, F32(10.0))
        dyn = np.stack(
            [zm, np.broadcast_to(lr[:, None, :], (B, N, M)), zl, np.broadcast_to(lc[:, None, :], (B, N, M))], axis=-1
        )
        pre = static + dyn @ self.w_dyn
        last = np.maximum(pre, F32(0)) @ w["feedback_head.g.2.weight"].T + w["feedback_head.g.2.bias"]
        u = c1 * np.tanh(hp @ f2.transpose(0, 2, 1) + last[..., 0])
        z0 = np.minimum(np.stack([zm.min(axis=-1), zl.min(axis=-1), phi], axis=-1), F32(10.0))
        u0 = c1 * np.tanh(hp @ w["f_null"] + _mlp(w, "feedback_head.g0", z0)[..., 0])
        return np.concatenate([u, u0[..., None]], axis=-1)


def _biased(u: np.ndarray, bias: float) -> np.ndarray:
    if not bias:
        return u
    out = u.copy()
    out[..., -1] += F32(bias)
    return out


def _seed_twins(dec: _Decoding, committed: np.ndarray, bias: float) -> np.ndarray:
    """:func:`solvers.grip.policy._seed_twins`: identical agents each get a first node before the rounds."""
    a = dec.agents[..., 2:]
    twin = (a[:, :, None, :] == a[:, None, :, :]).all(axis=-1).sum(axis=2) > 1  # (B, M)
    if not twin.any():
        return committed
    M = a.shape[1]
    for j in range(M):
        if not twin[:, j].any():
            continue
        logp = log_softmax(_biased(dec.head(committed), bias))
        free = (committed < 0) & (logp[..., j] >= logp[..., M])
        score = np.where(free, logp[..., j], F32(-np.inf))
        best = score.argmax(axis=1)
        for b in np.nonzero(twin[:, j] & free.any(axis=1))[0]:
            committed[b, best[b]] = j
    return committed


def decode_rounds(
    policy: NumpyPolicy, nodes: np.ndarray, agents: np.ndarray, rounds: int, bias: float = 0.0
) -> np.ndarray:
    """:func:`solvers.grip.policy.decode_rounds`, greedy: the assignments ``(B, N)`` (``-1`` = unassigned)."""
    dec = _Decoding(policy, nodes, agents)
    B, N, M = nodes.shape[0], nodes.shape[1], agents.shape[1]
    committed = _seed_twins(dec, np.full((B, N), -1, dtype=np.int64), bias)
    for r in range(rounds):
        free = committed < 0
        K = int(free.sum(axis=1).max())
        if K == 0:
            break
        if K < N:  # the free nodes only (first in each row, in index order)
            rows = np.argsort((~free).astype(np.uint8), axis=1, kind="stable")[:, :K]
            logp = np.zeros((B, N, M + 1), dtype=F32)
            np.put_along_axis(logp, rows[..., None], log_softmax(_biased(dec.head(committed, rows), bias)), axis=1)
        else:
            logp = log_softmax(_biased(dec.head(committed), bias))
        choice = logp.argmax(axis=-1)
        conf = np.take_along_axis(logp, choice[..., None], axis=2)[..., 0]
        if r == rounds - 1:
            return np.where(free & (choice < M), choice, committed)
        cand = free & (choice < M)
        take = np.ceil(cand.sum(axis=1).astype(F32) / F32(rounds - r)).astype(np.int64)
        order = np.argsort(-np.where(cand, conf, F32(-np.inf)), axis=1, kind="stable")
        rank = np.empty_like(order)
        np.put_along_axis(rank, order, np.broadcast_to(np.arange(N), order.shape), axis=1)
        committed = np.where(cand & (rank < take[:, None]), choice, committed)
    return committed


def greedy_assignments(
    policy: NumpyPolicy,
    instances: Sequence[Instance],
    *,
    symmetries: Sequence[int] | None = None,
    rounds: int | None = None,
    unassigned_bias: float = 0.0,
) -> list[np.ndarray]:
    """:func:`solvers.grip.inference.greedy_assignments` in numpy, for instances of one size (a batch without
    padding: the symmetries of one instance): the greedy assignment ``(N,)`` of each."""
    feats = [
        instance_features(inst, policy.config.beta, 0 if symmetries is None else int(symmetries[b]))
        for b, inst in enumerate(instances)
    ]
    if len({(nf.shape[0], af.shape[0]) for nf, af in feats}) != 1:
        raise ValueError("the numpy forward decodes instances of one size only (no padding)")
    nodes, agents = np.stack([nf for nf, _ in feats]), np.stack([af for _, af in feats])
    M, N = agents.shape[1], nodes.shape[1]
    if N == 0:
        return [np.empty(0, dtype=np.int64) for _ in instances]
    if policy.config.feedback:
        R = rounds or default_rounds(policy.config.rounds, N)
        out = decode_rounds(policy, nodes, agents, R, unassigned_bias)
    else:
        out = log_softmax(independent_logits(policy, nodes, agents)).argmax(axis=-1)
        out = np.where(out >= M, -1, out)
    return [out[b].astype(np.int64) for b in range(len(instances))]


def blas_threads(n: int | None) -> contextlib.AbstractContextManager[Any]:
    """The block with ``n`` BLAS threads (default 1). The network's products are small: on a shared machine
    OpenBLAS's thread pool made a ⟨5,50⟩ decoding 25x slower (1.35 s against 0.054 s on one thread)."""
    try:
        from threadpoolctl import threadpool_limits  # with scikit-learn, a core dependency
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(n or 1, user_api="blas")


def numpy_assignments(
    instance: Instance,
    checkpoint: str | None,
    symmetries: Sequence[int],
    rounds: int | None,
    unassigned_bias: float,
    threads: int | None = None,
) -> tuple[np.ndarray, float, float]:
    """The greedy candidates ``(len(symmetries), N)`` of ``instance``, the model's ``beta`` and the seconds the
    decodings took, as :func:`solvers.grip.inference.policy_assignments` gives them without samples
    (``threads``: BLAS threads, see :func:`blas_threads`)."""
    policy = load_policy(checkpoint, NUMPY)
    N = instance.num_nodes
    t = time.perf_counter()
    parts = [np.empty((0, N), dtype=np.int64)]
    if symmetries:
        with blas_threads(threads):
            parts.append(
                np.stack(
                    greedy_assignments(
                        policy,
                        [instance] * len(symmetries),
                        symmetries=symmetries,
                        rounds=rounds,
                        unassigned_bias=unassigned_bias,
                    )
                )
            )
    return np.concatenate(parts, axis=0), float(policy.config.beta), time.perf_counter() - t


__all__ = [
    "NumpyPolicy",
    "blas_threads",
    "decode_rounds",
    "encode",
    "greedy_assignments",
    "independent_logits",
    "log_softmax",
    "numpy_assignments",
    "read_checkpoint",
    "serves",
]
