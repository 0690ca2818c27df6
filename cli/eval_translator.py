"""`syfis eval translator` — not landed yet."""

from cli.common import not_landed

register = not_landed("eval-translator", 7, "Evaluate a translator checkpoint on a SyFiS split.")
