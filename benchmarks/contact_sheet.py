"""Contact sheets of the synthetic worlds for docs/synthetic-world.md.

    python benchmarks/contact_sheet.py --category mug --world wide --n 48 -o docs/img/mug_wide.png

Instances are the first ``n`` seeds of the training split (seed 0 on); last line
``sheet=PATH instances=N families=…`` (how many tiles of each family).
"""

from __future__ import annotations

import argparse
from collections import Counter

from kpamctl.synth.contact_sheet import contact_sheet, write_contact_sheet
from kpamctl.synth.instance import WORLDS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--category", choices=("mug", "shoe"), required=True)
    ap.add_argument("--world", choices=WORLDS, default="wide")
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--columns", type=int, default=8)
    ap.add_argument("--tile", type=int, default=160, help="tile size, pixels")
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args()
    seeds = list(range(args.n))
    sheet = contact_sheet(args.category, seeds, world=args.world, columns=args.columns, tile_px=args.tile)
    path = write_contact_sheet(args.output, sheet)
    families = Counter(sheet.families)
    print(f"sheet={path} instances={len(seeds)} families=" + ",".join(f"{k}:{v}" for k, v in sorted(families.items())))


if __name__ == "__main__":
    main()
