"""How far GRIP's learned assignment is from a teacher's, and what the gap costs (the imitation study).

On held-out labelled instances (``benchmarks/data/grip_labels/labels_heldout_unassigned.jsonl.gz``: 150
instances of the training distribution, M in [5, 10], N in [5M, 100], labelled by ``pyvrp`` at 0.25 s with the
``unassigned`` rule, so that a node's label is the teacher's agent or -1 when the teacher leaves it out), for
each policy (``--checkpoint LABEL=PATH``, ``shipped:NAME`` accepted):

- ``acc visited``: share of the teacher-visited nodes whose greedy-decoded agent is the teacher's;
- ``policy``: mean R of greedy decoding + stages III-IV (the ``grip`` method's default pipeline), as a ratio
  to ``insertion`` on the same instances;
- ``policy, teacher's visited labels``: the same with the teacher's agent put in for every teacher-visited
  node (the policy's choice kept for the others) -- what perfect imitation of the visited nodes would give;
- ``policy, teacher's unvisited labels``: the other way round (the nearest-start rule for the left-out nodes);
- and once, the teacher's own partition (left-out nodes to the nearest start depot) through stages III-IV,
  the same partition with 5-40 % of the nodes given a random agent (how robust the pipeline is to
  unstructured label errors), and the teacher's reward itself.

Command (what produced ``benchmarks/results/grip_imitation.md``)::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_imitation --checkpoint shipped=shipped:grip \\
        previous=shipped:grip_s3reward edge=shipped:grip_edge
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from benchmarks import _common as C

#: Shares of randomly reassigned nodes for the robustness line.
NOISE = (0.05, 0.1, 0.2, 0.4)

HELDOUT = Path(__file__).resolve().parent / "data" / "grip_labels" / "labels_heldout_unassigned.jsonl.gz"


def _teacher_rewards(insts: list, labels: list, nearest: list, arrs: list, cfg: Any) -> tuple[list, dict]:
    """The rollout rewards of the teacher's partition (left-out nodes to the nearest start depot), and, per share
    of :data:`NOISE`, those of the same partition with that share of the nodes given a random agent (seed 0)."""
    from solvers.grip.rollout import rollout_rewards

    teacher = []
    for lab, ns, arr in zip(labels, nearest, arrs, strict=True):
        a = np.where(lab >= 0, lab, ns)
        teacher.append(float(rollout_rewards(arr, a[None], cfg)[0]))
    noisy: dict[float, list[float]] = {}
    rng = np.random.default_rng(0)
    for share in NOISE:
        vals = []
        for inst, lab, ns, arr in zip(insts, labels, nearest, arrs, strict=True):
            a = np.where(lab >= 0, lab, ns)
            flip = rng.random(a.size) < share
            a[flip] = rng.integers(inst.num_agents, size=int(flip.sum()))
            vals.append(float(rollout_rewards(arr, a[None], cfg)[0]))
        noisy[share] = vals
    return teacher, noisy


def _policy_rewards(path: str, insts: list, labels: list, nearest: list, arrs: list, cfg: Any) -> dict[str, list]:
    """A policy's accuracy on the teacher-visited and left-out nodes, and the rollout rewards of its assignment,
    of it with the teacher's visited labels put in, and of it with the left-out nodes at their nearest depot."""
    import torch

    from solvers.grip.checkpoint import load_policy
    from solvers.grip.features import collate
    from solvers.grip.rollout import rollout_rewards

    model = load_policy(path, "cpu")
    out: dict[str, list] = {k: [] for k in ("acc_v", "acc_u", "pol", "vis", "unv")}
    with torch.inference_mode():
        for inst, lab, ns, arr in zip(insts, labels, nearest, arrs, strict=True):
            a = model(collate([inst], model.config.beta))[0, : inst.num_nodes].argmax(-1).numpy()
            a = np.where(a >= inst.num_agents, -1, a).astype(np.int64)
            vis = lab >= 0
            if vis.any():
                out["acc_v"].append(float((a[vis] == lab[vis]).mean()))
            if (~vis).any():
                out["acc_u"].append(float((a[~vis] == ns[~vis]).mean()))
            r = rollout_rewards(arr, np.stack([a, np.where(vis, lab, a), np.where(vis, a, ns)]), cfg)
            for k, v in zip(("pol", "vis", "unv"), r, strict=True):
                out[k].append(v)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", nargs="+", default=["shipped=shipped:grip"], metavar="LABEL=PATH")
    ap.add_argument("--labels", type=Path, default=HELDOUT, help="held-out label file (unassigned rule)")
    ap.add_argument("--out", type=Path, default=C.RESULTS / "grip_imitation.md")
    args = ap.parse_args(argv)
    C.quiet_instance_warnings()
    import torch

    from solvers.grip.imitation import load_labels
    from solvers.grip.rollout import InstanceArrays, RolloutConfig

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    insts, labels, teacher_r = load_labels([args.labels])
    cfg = RolloutConfig()
    ins = np.asarray([mssbcr.solve(i, "insertion").evaluation.reward for i in insts])
    arrs = [InstanceArrays.of(i) for i in insts]
    # the nearest start depot of every node, per instance
    nearest = [inst.dist[np.asarray(inst.starts)][:, inst.num_depots :].argmin(axis=0) for inst in insts]

    def ratio(values: list[float]) -> float:
        return float(np.mean(values) / ins.mean())

    teacher_roll, noisy = _teacher_rewards(insts, labels, nearest, arrs, cfg)
    visited_share = float(np.mean([(lab >= 0).mean() for lab in labels]))
    lines = [
        "# GRIP: learned assignment against a teacher's (held-out imitation study)",
        "",
        f"Command: `{C.command_line('grip_imitation', argv)}`; {len(insts)} held-out instances of the training "
        f"distribution (M in [5,10], N in [5M,100]), teacher `pyvrp` 0.25 s; {100 * visited_share:.1f} % of the "
        f"nodes are teacher-visited. Means of R as ratios to `insertion` ({ins.mean():.3f}) on the same instances.",
        "",
        f"- teacher (`pyvrp` 0.25 s) itself: {float(np.mean(teacher_r) / ins.mean()):.4f}",
        f"- teacher's partition (left-out nodes to the nearest start depot) through stages III-IV: "
        f"{ratio(teacher_roll):.4f}",
        "- the same with a random share of the nodes given a uniformly random agent (seeded): "
        + ", ".join(f"{100 * k:.0f} % -> {ratio(v):.4f}" for k, v in noisy.items()),
        "",
        "| policy | acc visited | acc left-out (nearest start) | policy | policy, teacher's visited labels | "
        "policy, teacher's left-out labels |",
        "|---|---|---|---|---|---|",
    ]
    for item in args.checkpoint:
        label, _, path = item.partition("=")
        r = _policy_rewards(path or label, insts, labels, nearest, arrs, cfg)
        lines.append(
            f"| {label} | {100 * np.mean(r['acc_v']):.1f} % | {100 * np.mean(r['acc_u']):.1f} % | "
            f"{ratio(r['pol']):.4f} | {ratio(r['vis']):.4f} | {ratio(r['unv']):.4f} |"
        )
    lines += ["", f"Total time {time.perf_counter() - t0:.0f} s."]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
