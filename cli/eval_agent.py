"""`syfis eval agent` — not landed yet."""

from cli.common import not_landed

register = not_landed("eval-agent", 8, "Evaluate an agent or score a predictions file.")
