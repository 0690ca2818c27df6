"""`syfis train translator` — not landed yet."""

from cli.common import not_landed

register = not_landed("train-translator", 7, "Pre-train the translator (SIG + DSL) on SyFiS shards.")
