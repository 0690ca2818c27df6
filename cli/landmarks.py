"""`syfis landmarks` — not landed yet."""

from cli.common import not_landed

register = not_landed("landmarks", 4, "Detect landmarks per view into the cached landmark table.")
