"""What accuracy costs on a scene, as ratios measured in one run: `surfaceflow cost` with the wall
time of every setting divided by that of the scene as given (the base run).

Run: .venv/bin/python bench/cost.py [SCENE] [--out DIR] [--np 2]

The study itself (runs, errors, recommendation) is `analysis.cost.CostStudy`; this prints its cost
side: each DEM setting's wall time over the base run's, the averaging times over the base run's
averaging, the coarse-graining settings' CPU time over the default heaviside bins', and the theory's
solutions over the analytical one. A study already in --out is reused (its runs are not redone).
"""
from __future__ import annotations

import argparse
import sys

import record

from analysis.cost import CostStudy
from dem_cases import get_scene


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default="default")
    parser.add_argument("--out", default="out/bench-cost")
    parser.add_argument("--np", type=int, default=2)
    record.add_arguments(parser)
    args = parser.parse_args()
    results = CostStudy(get_scene(args.scene), args.out, np_ranks=args.np,
                        progress=lambda text: print(text, file=sys.stderr, flush=True)).run().results
    families = {f["family"]: f for f in results["families"]}
    base = next(r for r in families["stiffness"]["rows"] if r["setting"] == results["base"])["wall_time_s"]
    print(f"base run {results['base']}: {base:.0f} s")
    measured = {f"base run {results['base']}": (base, "s")}
    for fam in ("stiffness", "timestep"):
        for r in families[fam]["rows"]:
            print(f"{fam:>16} {r['setting']:<18} {r['wall_time_s'] / base:6.2f}x the base run")
            measured[f"{fam} {r['setting']} / the base run"] = (r["wall_time_s"] / base, "×")
    cg = families["coarse-graining"]["rows"]
    default = next(r for r in cg if r["setting"] == "heaviside 0.5")["wall_time_s"]
    for r in cg:
        print(f"{'coarse-graining':>16} {r['setting']:<18} {r['wall_time_s'] / default:6.2f}x heaviside 0.5")
        measured[f"coarse-graining {r['setting']} / heaviside 0.5"] = (r["wall_time_s"] / default, "×")
    rows = families["theory"]["rows"]
    if rows:
        analytical = rows[0]["wall_time_s"]
        for r in rows[1:-1]:
            print(f"{'theory':>16} {r['setting']:<18} {r['wall_time_s'] / analytical:8.0f}x the analytical solution")
            measured[f"theory {r['setting']} / the analytical solution"] = (r["wall_time_s"] / analytical, "×")
    if not args.no_record:
        record.write(f"cost, {args.scene}", measured)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
