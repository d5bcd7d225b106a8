"""Stage I inputs: node and agent features of an instance, normalised, padded into batches.

Per instance (``N`` nodes, ``M`` agents):

- node features ``(N, 3)``: ``[x, y, phi]`` with ``phi = beta * r`` (eq. 5);
- agent features ``(M, 7)``: ``[c_x, c_y, s_x, s_y, e_x, e_y, B]``: current position ``c`` (the start depot
  before any move), start depot ``s`` and end depot ``e`` (the paper's single depot ``d``, split because
  agents here may end elsewhere; equal for closed tours) and the budget ``B``.

Normalisation (one scale per instance). Coordinates are mapped by ``x' = (x - lo) / s`` with
``lo = min(0, min coords)`` per axis and ``s = max(1, max extent of the shifted coordinates)``; budgets become
``B / s`` (lengths scale with coordinates); rewards become ``r / max(1, max r)``. Data inside
``[0, 1]^2`` with rewards in ``[0, 1]`` (the paper's distribution) is therefore left exactly as it is, and
TOP files or graph instances with large coordinates are brought to the unit box the model was trained on.
The routing stages never use features: they run on the instance's true distance matrix.

A batch pads instances with different ``M`` and ``N`` to ``(B, N_max, .)`` / ``(B, M_max, .)`` with boolean
masks (True = a real entry).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mssbcr.instance import Instance

NODE_DIM = 3
AGENT_DIM = 7

#: The eight symmetries of the unit square, as (swap x/y, flip x, flip y); index 0 is the identity.
SYMMETRIES: tuple[tuple[bool, bool, bool], ...] = tuple(
    (swap, fx, fy) for swap in (False, True) for fx in (False, True) for fy in (False, True)
)


def _scale(instance: Instance) -> tuple[np.ndarray, float, float]:
    c = instance.coords
    lo = np.minimum(c.min(axis=0), 0.0) if c.size else np.zeros(2)
    ext = float((c - lo).max()) if c.size else 1.0
    s = max(1.0, ext)
    rmax = float(instance.rewards.max()) if instance.num_nodes else 1.0
    return lo, s, max(1.0, rmax)


def _transform(xy: np.ndarray, symmetry: int) -> np.ndarray:
    swap, fx, fy = SYMMETRIES[symmetry]
    out = xy[:, ::-1].copy() if swap else xy.copy()
    if fx:
        out[:, 0] = 1.0 - out[:, 0]
    if fy:
        out[:, 1] = 1.0 - out[:, 1]
    return out


def instance_features(instance: Instance, beta: float = 1.0, symmetry: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(node_feat (N, 3), agent_feat (M, 7))`` float32 for one instance.

    ``symmetry`` in ``0..7`` applies one of :data:`SYMMETRIES` to the normalised coordinates (test-time
    augmentation); distances are invariant under all eight, so the routing is unchanged.
    """
    lo, s, rscale = _scale(instance)
    nodes = _transform((instance.nodes - lo) / s, symmetry)
    depots = _transform((instance.depots - lo) / s, symmetry)
    phi = beta * instance.rewards / rscale
    node_feat = np.concatenate([nodes, phi[:, None]], axis=1)
    st = depots[instance.starts]
    en = depots[instance.ends]
    agent_feat = np.concatenate([st, st, en, (instance.budgets / s)[:, None]], axis=1)
    return node_feat.astype(np.float32), agent_feat.astype(np.float32)


@dataclass(frozen=True, eq=False)
class Batch:
    """Padded features of ``B`` instances (torch tensors).

    - ``nodes``: ``(B, N_max, 3)``; ``node_mask``: ``(B, N_max)`` bool, True for real nodes.
    - ``agents``: ``(B, M_max, 7)``; ``agent_mask``: ``(B, M_max)`` bool, True for real agents.
    - ``sizes``: ``((N_b, M_b), ...)`` per instance.
    """

    nodes: object
    node_mask: object
    agents: object
    agent_mask: object
    sizes: tuple[tuple[int, int], ...]

    def to(self, device: object) -> Batch:
        return Batch(
            self.nodes.to(device),
            self.node_mask.to(device),
            self.agents.to(device),
            self.agent_mask.to(device),
            self.sizes,
        )


def collate(instances: Sequence[Instance], beta: float = 1.0, symmetries: Sequence[int] | None = None) -> Batch:
    """Pad the features of ``instances`` into one :class:`Batch` (``symmetries[b]`` per instance)."""
    import torch

    feats = [
        instance_features(inst, beta, 0 if symmetries is None else int(symmetries[b]))
        for b, inst in enumerate(instances)
    ]
    B = len(feats)
    n_max = max(1, max(f[0].shape[0] for f in feats))
    m_max = max(f[1].shape[0] for f in feats)
    nodes = np.zeros((B, n_max, NODE_DIM), dtype=np.float32)
    agents = np.zeros((B, m_max, AGENT_DIM), dtype=np.float32)
    nmask = np.zeros((B, n_max), dtype=bool)
    amask = np.zeros((B, m_max), dtype=bool)
    sizes = []
    for b, (nf, af) in enumerate(feats):
        n, m = nf.shape[0], af.shape[0]
        nodes[b, :n] = nf
        agents[b, :m] = af
        nmask[b, :n] = True
        amask[b, :m] = True
        sizes.append((n, m))
    return Batch(
        torch.from_numpy(nodes),
        torch.from_numpy(nmask),
        torch.from_numpy(agents),
        torch.from_numpy(amask),
        tuple(sizes),
    )
