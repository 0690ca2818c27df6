"""`syfis inspect` — not landed yet."""

from cli.common import not_landed

register = not_landed("inspect", 6, "Summarise, validate and report on a built SyFiS dataset.")
