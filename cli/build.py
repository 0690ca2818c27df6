"""`syfis build` — not landed yet."""

from cli.common import not_landed

register = not_landed("build", 5, "Build SyFiS for a split: landmark sets, triplets, sharded Parquet.")
