"""The settings sweep behind ``city``'s defaults, on an instance no table reports (uniform ⟨50,10000⟩ seed 5).

Each value of one ``city`` parameter runs at ``--time-limit`` in this process after one ``insertion``; the
line shows the reward's ratio to that ``insertion``, the iterations and the improvements. The defaults'
comments (``region`` 24, ``neighbours`` 24, ``REFILL_K``) cite these runs:

    python -m benchmarks.city_tuning --param region --values 8,12,24,48
    python -m benchmarks.city_tuning --param neighbours --values 16,24,32,40,48
"""

from __future__ import annotations

import argparse

import mssbcr


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--param", default="region", choices=("region", "neighbours"))
    ap.add_argument("--values", default="8,12,24,48")
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=10.0)
    args = ap.parse_args(argv)
    inst = mssbcr.generators.uniform(args.agents, args.nodes, seed=args.seed)
    ins = mssbcr.solve(inst, "insertion")
    print(f"insertion {ins.reward:.1f} in {ins.runtime:.2f} s")
    for value in (int(v) for v in args.values.split(",")):
        res = mssbcr.solve(inst, "city", time_limit=args.time_limit, **{args.param: value})
        print(f"{args.param}={value}: x{res.reward / ins.reward:.4f}, {res.stats['iterations']} iterations, "
              f"{res.stats['improvements']} improvements", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
