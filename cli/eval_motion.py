"""`syfis eval motion` — not landed yet."""

from cli.common import not_landed

register = not_landed("eval-motion", 3, "Measure move categories against FG-R2R human sub-instructions.")
