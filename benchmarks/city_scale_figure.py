"""The README's city-scale picture: ``city`` routes over Seattle (⟨50,10000⟩ from the incident points).

python -m benchmarks.city_scale_figure --time-limit 10 --out docs/city_seattle.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mssbcr
from mssbcr.plotting import save_plot


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--city", default="seattle")
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=Path("docs/city_seattle.png"))
    args = ap.parse_args(argv)
    inst = mssbcr.generators.incidents(args.city, args.agents, args.nodes, args.seed)
    res = mssbcr.solve(inst, "city", time_limit=args.time_limit, seed=args.seed)
    title = (
        f"{args.city}, {args.agents} agents, {args.nodes:,} sites: city at {args.time_limit:g} s, reward "
        f"{res.reward:,.0f} (bound {res.bound:,.0f})"
    )
    save_plot(inst, res.solution, args.out, title=title, dpi=110, size=8.0)
    print(res.summary().splitlines()[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
