"""``python -m syfis.sample OUT [--preset default|ablation] [--images] [--features] [--plans]``: write a
sample world into OUT (``--preset ablation``: the world where landmarks decide moves)."""

from __future__ import annotations

import argparse
import sys
import time

from syfis.errors import SyfisError


def main(argv: list[str] | None = None) -> int:
    from syfis.sample.presets import PRESETS
    from syfis.sample.world import SampleWorldConfig, build_sample_world

    d = SampleWorldConfig()
    parser = argparse.ArgumentParser(prog="python -m syfis.sample", description=__doc__)
    parser.add_argument("out", help="folder to write (created; must be empty or an earlier sample world)")
    parser.add_argument("--images", action="store_true", help="also render the 36 view images per viewpoint")
    parser.add_argument("--features", action="store_true", help="also write features/sample_features.h5")
    parser.add_argument("--plans", action="store_true", help="also draw plans/<scan>.png floor plans")
    parser.add_argument(
        "--preset", choices=sorted(PRESETS), default=d.preset,
        help="default: the small world of the tests; ablation: more houses, per-view rooms, landmark cues",
    )
    parser.add_argument("--feature-dim", type=int, default=d.feature_dim)
    parser.add_argument("--seed", type=int, default=d.seed)
    # counts default to the preset's (None: not given)
    parser.add_argument("--train-houses", type=int, default=None)
    parser.add_argument("--unseen-houses", type=int, default=None)
    parser.add_argument("--test-houses", type=int, default=None)
    parser.add_argument("--paths-per-house", type=int, default=None)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        world = build_sample_world(
            args.out,
            seed=args.seed,
            num_train_houses=args.train_houses,
            num_unseen_houses=args.unseen_houses,
            num_test_houses=args.test_houses,
            paths_per_house=args.paths_per_house,
            images=args.images,
            features=args.features,
            plans=args.plans,
            feature_dim=args.feature_dim,
            progress=True,
            preset=args.preset,
        )
    except SyfisError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    scans = world.graphs().scans()
    print(f"sample world: {len(scans)} houses in {world.root} ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
