"""`syfis vocab landmarks` — not landed yet."""

from cli.common import not_landed

register = not_landed("landmarks", 4, "Derive the landmark vocabulary from R2R train instructions.")
