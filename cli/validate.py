"""`syfis validate` — not landed yet."""

from cli.common import not_landed

register = not_landed("validate", 2, "Check a data dir: graphs, R2R splits, FG-R2R, annotations.")
