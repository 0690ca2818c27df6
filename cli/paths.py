"""`syfis paths` — not landed yet."""

from cli.common import not_landed

register = not_landed("paths", 5, "Sample augmentation trajectories from the graphs into an R2R-format file.")
