"""Fresh scenario files of mixed kinds, drawn from a seed: an unseen set on demand.

Each file is :func:`uav_spline_env.scenarios.random_layout`, all drawn from one stream
seeded by ``--seed``: its own airspace (100 m to 5 km across, 30 to 600 m tall), start and
goal, buffer (0 to 20 m) and up to 40 cylinders and boxes (thin poles to wide blocks,
full-height or floating); about a third give their own waypoint track (2 to 20 points, which
may cross obstacles). The ``"train-mixed"`` split draws the same kind from per-seed streams
(``mixed_layout``), so for a ``--seed`` outside its :data:`~uav_spline_env.scenarios.MIXED_SEEDS`
(100000-107999) these files are not in it. None of this generator's files were used to
train the shipped policy or to choose ``ppo``'s decoding, so with a new ``--seed`` it is a set no
solver has seen: the check ``hard_layouts.py`` runs on the tester's files, on files nobody
picked.

Run: ``python benchmarks/random_layouts.py --out DIR [--n 40] [--seed 1]``, then
``python benchmarks/hard_layouts.py --scenarios DIR --methods ga,ppo,ppo+refine``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from uav_spline_env.io import save_scenario
from uav_spline_env.scenarios import random_layout


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder to write the files into")
    parser.add_argument("--n", type=int, default=40, help="number of files (default 40)")
    parser.add_argument("--seed", type=int, default=1, help="generator seed (default 1)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for i in range(args.n):
        scenario = random_layout(f"s{args.seed}-{i:02d}", rng)
        save_scenario(scenario, out / f"{scenario.name}.json")
    print(f"wrote {args.n} scenario files to {out}")


if __name__ == "__main__":
    main()
