"""What GRIP v2's decoding is worth on held-out teacher labels: rounds, checkpoints, the teacher's ceiling.

For each held-out label set (PyVRP partitions of instances nobody trained on, written here once with
:func:`solvers.grip.imitation.make_labels`): the mean reward of ``insertion``, of each checkpoint's greedy
decoding at each number of rounds through stages III-IV (plain and with re-optimised tours), and of the
teacher's own partition with its left-out nodes unassigned (the ceiling of a perfect imitation), all as ratios
to ``insertion``; plus the share of teacher-visited nodes on the teacher's agent and of left-out nodes left
unassigned. What produced the study in ``solvers/grip/weights/README.md``::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_rounds_study --checkpoint shipped:grip --rounds 6 12

(the other checkpoints of that study were training runs that are not shipped).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from solvers.compose.grip import teacher as label_teacher
from solvers.grip.imitation import load_labels, make_labels

#: (file, seed, count, teacher seconds, sizes, kind) of the held-out sets.
HELD_OUT = (
    ("held_uniform.jsonl", 99, 80, 0.15, (5, 10, 5, 100), "uniform"),
    ("held_shared.jsonl", 98, 60, 0.15, (2, 4, 5, 100), "shared"),
    ("held_large.jsonl", 97, 24, 0.5, (5, 20, 10, 300), "uniform"),
)


def study(checkpoint: str, rounds: list[int], folder: Path) -> list[str]:
    import torch

    from solvers.grip.checkpoint import load_policy
    from solvers.grip.features import collate
    from solvers.grip.policy import decode
    from solvers.grip.rollout import InstanceArrays, RolloutConfig, rollout_tours

    torch.set_num_threads(1)
    model = load_policy(checkpoint)
    plain, reopt = RolloutConfig(reoptimize=False), RolloutConfig(reoptimize=True)
    lines = [
        "| set | rounds | model | model, re-optimised | teacher's partition | visited on teacher's agent "
        "| left-out left unassigned |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, seed, count, limit, sizes, kind in HELD_OUT:
        path = folder / name
        if not path.is_file():
            make_labels(
                path, count, seed=seed, teacher=label_teacher("pyvrp", limit), sizes=sizes, kind=kind, progress=False
            )
        insts, labels, _ = load_labels([path], visited_only=True)
        ins = np.mean([mssbcr.solve(i, "insertion").reward for i in insts])
        pairs = list(zip(insts, labels, strict=True))
        teacher = np.mean([rollout_tours(InstanceArrays.of(i, 1.0), lab, plain)[2] for i, lab in pairs])
        for r in rounds:
            got, got_re, vis, unv = [], [], [], []
            for inst, lab in pairs:
                with torch.inference_mode():
                    a = decode(model, collate([inst], model.config.beta), rounds=r)[0, 0].numpy()
                arr = InstanceArrays.of(inst, model.config.beta)
                got.append(rollout_tours(arr, a, plain)[2])
                got_re.append(rollout_tours(arr, a, reopt)[2])
                seen = lab >= 0
                if seen.any():
                    vis.append(np.mean(a[seen] == lab[seen]))
                if (~seen).any():
                    unv.append(np.mean(a[~seen] == -1))
            share_vis = np.mean(vis) if vis else float("nan")
            share_unv = np.mean(unv) if unv else float("nan")
            lines.append(
                f"| {name} ({len(insts)}) | {r} | {np.mean(got) / ins:.4f} | {np.mean(got_re) / ins:.4f} | "
                f"{teacher / ins:.4f} | {share_vis:.3f} | {share_unv:.3f} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="shipped:grip", help="a feedback checkpoint (path or shipped:NAME)")
    ap.add_argument("--rounds", type=int, nargs="+", default=[1, 3, 6, 12, 24, 48])
    ap.add_argument("--data", type=Path, default=Path("runs/grip_rounds_study"), help="folder of the held-out sets")
    a = ap.parse_args(argv)
    a.data.mkdir(parents=True, exist_ok=True)
    print("\n".join(study(a.checkpoint, a.rounds, a.data)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
