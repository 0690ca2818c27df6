"""`syfis download` — not landed yet."""

from cli.common import not_landed

register = not_landed("download", 2, "Download public R2R data and Matterport3D graphs into a data dir.")
