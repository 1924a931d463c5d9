"""The design mix of a synthetic world: shares of families and modifiers over a seed range.

    python benchmarks/world_mix.py --category mug --seeds 3000 3400

Draws parameters only (no meshes). Last line ``category=… world=… seeds=… families=name:share,…``.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import asdict

from kpamctl.synth.instance import WORLDS

FLAGS = {"mug": ("thick_wall", "small_body", "small_handle", "handle_near_rim"),
         "shoe": ("rocker", "platform", "narrow_collar", "heel_tab")}


def params_of(category: str, seed: int, world: str) -> dict:
    """The instance parameters of ``seed`` (flattened: a mug's shape fields at the top level)."""
    if category == "mug":
        from kpamctl.synth.mug import sample_mug_params

        p = asdict(sample_mug_params(seed, world))
        return {**p, **(p.pop("shape") or {})}
    from kpamctl.synth.shoe import sample_shoe_params

    return asdict(sample_shoe_params(seed, world))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--category", choices=sorted(FLAGS), required=True)
    ap.add_argument("--world", choices=WORLDS, default="wide")
    ap.add_argument("--seeds", type=int, nargs=2, default=(3000, 3400), metavar=("FIRST", "END"))
    args = ap.parse_args()
    rows = [params_of(args.category, s, args.world) for s in range(*args.seeds)]
    n = len(rows)

    def shares(key: str) -> str:
        counts = Counter(str(r.get(key, "classic")) for r in rows)
        return ",".join(f"{k}:{v / n:.2f}" for k, v in sorted(counts.items()))

    if args.category == "mug":
        print(f"handles={shares('handle_shape')}")
        print(f"facets={sum(bool(r.get('facets')) for r in rows) / n:.2f} scan={sum(r.get('noise_amplitude', 0) > 0 for r in rows) / n:.2f}")
    for flag in FLAGS[args.category]:  # a shoe lists its modifiers, a mug has a flag for each
        print(f"{flag}={sum(bool(r.get(flag)) or flag in r.get('modifiers', ()) for r in rows) / n:.2f}")
    print(f"category={args.category} world={args.world} seeds={n} families={shares('family')}")


if __name__ == "__main__":
    main()
