"""The settings sweep behind ``city``'s defaults, on an instance no table reports (uniform ⟨50,10000⟩ seed 5).

Each value of one ``city`` parameter runs at ``--time-limit`` (or for ``--iterations``, which a loaded machine
does not change) in this process after one ``insertion``; the line shows the reward's ratio to that
``insertion``, the iterations and the improvements. The defaults' comments (``region`` 24, ``neighbours`` 24,
``REFILL_K``, ``threshold`` 2) cite these runs:

    python -m benchmarks.city_tuning --param region --values 8,12,24,48
    python -m benchmarks.city_tuning --param neighbours --values 16,24,32,40,48
    python -m benchmarks.city_tuning --param threshold --values 0,1,2,4,8 --iterations 20000
"""

from __future__ import annotations

import argparse

import mssbcr


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--param", default="region", choices=("region", "neighbours", "threshold"))
    ap.add_argument("--values", default="8,12,24,48")
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--iterations", type=int, default=None, help="a fixed number of iterations instead")
    args = ap.parse_args(argv)
    inst = mssbcr.generators.uniform(args.agents, args.nodes, seed=args.seed)
    ins = mssbcr.solve(inst, "insertion")
    print(f"insertion {ins.reward:.1f} in {ins.runtime:.2f} s")
    kind = float if args.param == "threshold" else int
    budget = {"iterations": args.iterations} if args.iterations else {"time_limit": args.time_limit}
    for value in (kind(v) for v in args.values.split(",")):
        res = mssbcr.solve(inst, "city", **budget, **{args.param: value})
        print(
            f"{args.param}={value}: x{res.reward / ins.reward:.4f}, {res.stats['iterations']} iterations, "
            f"{res.stats['improvements']} improvements",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
