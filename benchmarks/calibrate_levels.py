"""Calibration and power of the transparency level's tests on seeded AR(1) pairs (README table).

Every error rate (the mean test under the null; HIGH and LOW with the true RMS exactly at τ; the
deviation SD interval missing σ on either side; the noise-floor rule's HIGH / LOW with the
excess exactly at τ) must stay ≤ 1.5 α; detection under a true shift of 0.5 σ and under a delay
of 0.4 s, and the floor's power for a twin of the baseline's process, are reported. Beside the
mean test, the exact test on the same pairs (true variance of the mean): how far a seed's rate
is the pairs' own luck. With several ``--seeds`` the tables pool all their pairs (the verdict
is on the pooled rates) and each seed's mean-test rates are listed. See
``analysis.calibration``.
Run: ``uv run python benchmarks/calibrate_levels.py [--pairs 1000] [--seeds 0,1,2] [--n 30001]``.
"""

from __future__ import annotations

import argparse
import time

from analysis.calibration import (
    calibrate,
    calibrate_floor,
    calibration_table,
    floor_table,
    pooled,
)

PHIS = (0.9, 0.99, 0.999)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--pairs", type=int, default=1000, help="pairs per φ and seed")
    p.add_argument("--n", type=int, default=30_001)
    p.add_argument("--seeds", default="0", help="comma-separated seeds, e.g. 0,1,2,3,4")
    p.add_argument("--seed", type=int, help="one seed (same as --seeds SEED)")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--floor-pairs", type=int, default=1000, help="quintuples per φ and seed")
    args = p.parse_args()
    seeds = [args.seed] if args.seed is not None else [int(s) for s in args.seeds.split(",")]
    t0 = time.perf_counter()
    per_seed = {
        phi: [calibrate(phi, n=args.n, pairs=args.pairs, alpha=args.alpha, seed=s) for s in seeds]
        for phi in PHIS
    }
    rates = [pooled(per_seed[phi]) for phi in PHIS]
    seeds_txt = ", ".join(map(str, seeds))
    print(f"AR(1) pairs: {args.pairs} per φ and seed, seeds {seeds_txt} "
          f"({len(seeds) * args.pairs} pairs per φ), n = {args.n:,}, α = {args.alpha:g} "
          f"({time.perf_counter() - t0:.0f} s)\n")  # fmt: skip
    print(calibration_table(rates))
    if len(seeds) > 1:
        print("\nMean test / exact test under the null, per seed:")
        for phi in PHIS:
            cells = ", ".join(
                f"{s}: {100 * r.null_mean_reject:.1f} / {100 * r.null_mean_exact:.1f} %"
                for s, r in zip(seeds, per_seed[phi], strict=True)
            )
            print(f"  φ = {phi:g}: {cells}")
    floors = [
        pooled(
            [
                calibrate_floor(phi, n=args.n, pairs=args.floor_pairs, alpha=args.alpha, seed=s)
                for s in seeds
            ]
        )
        for phi in PHIS
    ]
    print(f"\nNoise floor from 3 repeated baseline runs, {args.floor_pairs} quintuples per φ "
          f"and seed:\n")  # fmt: skip
    print(floor_table(floors))
    worst = max((v, k, r.phi) for r in [*rates, *floors] for k, v in r.errors().items())
    verdict = "met" if worst[0] <= 1.5 * args.alpha else "NOT MET"
    print(f"\nlargest error rate {100 * worst[0]:.1f} % ({worst[1]}, φ = {worst[2]:g}): "
          f"≤ 1.5 α = {150 * args.alpha:.1f} % {verdict}")  # fmt: skip
    if len(seeds) > 1:
        single = max(
            (r.null_mean_reject, r.null_mean_exact, s, phi)
            for phi in PHIS
            for s, r in zip(seeds, per_seed[phi], strict=True)
        )
        print(f"highest single seed's mean test {100 * single[0]:.1f} % (seed {single[2]}, "
              f"φ = {single[3]:g}; exact test on its pairs {100 * single[1]:.1f} %)")  # fmt: skip


if __name__ == "__main__":
    main()
