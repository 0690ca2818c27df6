"""`syfis train agent` — not landed yet."""

from cli.common import not_landed

register = not_landed("train-agent", 8, "Train the VLN-Trans navigation agent (IL + RL + SIG + SS).")
