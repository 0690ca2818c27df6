"""`syfis vocab motion` — not landed yet."""

from cli.common import not_landed

register = not_landed("motion", 3, "Extract the motion-verb dictionary from R2R train instructions.")
