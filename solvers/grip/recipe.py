"""One command that reproduces the shipped GRIP weights from scratch: labels, the faithful model, GRIP v2.

    python -m solvers.grip.recipe --run-dir runs/recipe            # about 3.2 h on 2 CPU cores

Every step is resumable and skipped when its output exists, so an interrupted run goes on where it stopped
(rerun the same command). Steps:

1. **Labels** (:mod:`solvers.grip.imitation`, teacher ``pyvrp``), two processes side by side: the two
   uniform files of the faithful model (M in [5,10], N in [5M,100], 0.15 s, seeds 10 and 11), then small
   (M in [2,5], N in [2M,50], 0.1 s), large (M in [5,20], N in [10M,300], 0.5 s, 590 rows), ``open``
   (start != end, M in [2,10], N in [5M,100], 0.15 s) and ``shared`` (TOP-like identical agents, M in
   [2,4], N in [5M,100], 0.15 s).
2. **Faithful model** (``grip_faithful.pt``): the paper's architecture, supervised on the visited nodes of
   the two uniform files, Adam from 3e-4 decaying to 3e-5 over 10,000 steps (the shipped file was trained
   with the same data and schedule in three hand-lowered phases, see ``weights/README.md``).
3. **GRIP v2, supervised** (``grip_v2_imitation.pt``): the ``feedback`` model with the "leave unassigned"
   column, initialised from step 2's encoder, supervised with teacher-forced commitments (``mixed``: half
   uniform, half grown from the depots) on all label files (the large file twice), batches of about 3,200
   nodes of similar size, Adam from 3e-4 decaying to 1e-5 over 8,000 steps.
4. **GRIP v2** (``grip.pt``): step 3's weights fine-tuned by round-based REINFORCE on the label files'
   instances (8 sampled decodings per instance through stages III-IV with re-optimised tours, advantages
   relative to the instance's mean, plus half the supervised loss), Adam at 2e-5, batches of about 1,600
   nodes, 1,000 steps (the shipped run was stopped by hand at step 1,000, its validation having peaked
   at step 400; 53 min on a core shared with a second run for half of it).

Each training step writes its run folder (``args.json``, ``curve.csv``, ``best.pt``, ``last.pt``); the
shipped files are the ``best.pt`` of steps 2, 3 and 4. PyVRP under a time limit is not bit-reproducible, so the
labels, and with them the weights, differ slightly from run to run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

#: (file, seed, count, time limit, sizes, kind) of every label file, in the order they are made.
LABELS: tuple[tuple[str, int, int, float, tuple[int, int, int, int], str], ...] = (
    ("labels_v10.jsonl", 10, 6000, 0.15, (5, 10, 5, 100), "uniform"),
    ("labels_v11.jsonl", 11, 6000, 0.15, (5, 10, 5, 100), "uniform"),
    ("labels_small.jsonl", 30, 3000, 0.1, (2, 5, 2, 50), "uniform"),
    ("labels_large.jsonl", 31, 590, 0.5, (5, 20, 10, 300), "uniform"),
    ("labels_open.jsonl", 41, 3000, 0.15, (2, 10, 5, 100), "open"),
    ("labels_shared.jsonl", 40, 3000, 0.15, (2, 4, 5, 100), "shared"),
)

FAITHFUL = [
    "--steps", "10000", "--imitation-steps", "10000", "--imitation-lr", "3e-4", "--imitation-lr-final", "3e-5",
    "--imitation-visited-only", "--val-size", "128", "--val-every", "250", "--checkpoint-every", "300",
    "--seed", "0", "--threads", "1",
]  # fmt: skip

V2 = [
    "--steps", "8000", "--imitation-steps", "8000", "--imitation-lr", "3e-4", "--imitation-lr-final", "1e-5",
    "--imitation-visited-only", "--imitation-tokens", "3200", "--unassigned", "--feedback",
    "--imitation-commit", "mixed",
    "--val-size", "128", "--val-every", "500", "--checkpoint-every", "300", "--seed", "0", "--threads", "1",
]  # fmt: skip


RL = [
    "--steps", "1000", "--samples", "8", "--lr", "2e-5", "--reoptimize", "--imitation-steps", "0",
    "--imitation-visited-only", "--imitation-tokens", "1600", "--imitation-commit", "mixed",
    "--rl-instances", "labels", "--imitation-mix", "0.5", "--unassigned", "--feedback", "--rounds", "12",
    "--val-size", "128", "--val-every", "100", "--checkpoint-every", "300", "--seed", "1", "--threads", "1",
]  # fmt: skip


def _label_cmd(folder: Path, row: tuple) -> list[str]:
    name, seed, count, limit, sizes, kind = row
    return [
        sys.executable, "-m", "solvers.grip.imitation", "--out", str(folder / name), "--count", str(count),
        "--seed", str(seed), "--time-limit", str(limit), "--kind", kind, "--sizes", *map(str, sizes),
        "--no-progress",
    ]  # fmt: skip


def _complete(path: Path, count: int) -> bool:
    return path.is_file() and sum(1 for _ in path.open()) >= count


def make_all_labels(folder: Path, jobs: int = 2) -> list[Path]:
    """Step 1: the label files in ``folder`` (``jobs`` processes at a time); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    todo = [row for row in LABELS if not _complete(folder / row[0], row[2])]
    running: list[subprocess.Popen] = []
    for row in todo:
        while len(running) >= jobs:
            running.pop(0).wait()
        running.append(subprocess.Popen(_label_cmd(folder, row), env=env))
    for p in running:
        if p.wait() != 0:
            raise SystemExit(f"label generation failed (exit {p.returncode}): {' '.join(p.args)}")
    return [folder / row[0] for row in LABELS]


def _train(run_dir: Path, args: list[str]) -> None:
    """``mssbcr train`` in ``run_dir``, resumed from its ``last.pt`` when there is one, skipped when done."""
    if (run_dir / "done").is_file():
        return
    cmd = [sys.executable, "-m", "mssbcr", "train", "--run-dir", str(run_dir), "--no-progress", *args]
    if (run_dir / "last.pt").is_file():
        cmd += ["--resume", str(run_dir / "last.pt")]
    subprocess.run(cmd, check=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    (run_dir / "done").write_text("")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Reproduce the shipped GRIP weights from scratch (resumable).")
    ap.add_argument("--run-dir", default="runs/recipe", help="folder of the labels and the two training runs")
    ap.add_argument("--jobs", type=int, default=2, help="label processes side by side")
    a = ap.parse_args(argv)
    root = Path(a.run_dir)
    labels = make_all_labels(root / "labels", a.jobs)
    uniform_files = [str(p) for p in labels[:2]]
    _train(root / "faithful", [*FAITHFUL, "--imitation-data", *uniform_files])
    files = [str(p) for p in labels]
    files.insert(4, files[3])  # the large file twice: 590 rows among 21,590
    _train(root / "v2", [*V2, "--imitation-data", *files, "--init-weights", str(root / "faithful" / "best.pt")])
    rl_files = [str(p) for p in labels]  # the large file once
    _train(root / "rl", [*RL, "--imitation-data", *rl_files, "--init-weights", str(root / "v2" / "best.pt")])
    print(
        f"faithful: {root / 'faithful' / 'best.pt'}; GRIP v2 supervised: {root / 'v2' / 'best.pt'}; "
        f"GRIP v2: {root / 'rl' / 'best.pt'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
