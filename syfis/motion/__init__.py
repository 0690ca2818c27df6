"""Motion indicators (docs/design.md §3): the phrase dictionary, move categories, agreement with humans.

spaCy is imported only by :mod:`syfis.motion.extract`, so importing this package stays cheap.
"""

from syfis.motion.phrasebook import PhraseBook
from syfis.motion.rules import (
    CATEGORIES,
    DEFAULT_THETA_E_DEG,
    DEFAULT_THETA_H_DEG,
    RULES,
    MotionRule,
    move_category,
    path_categories,
)

__all__ = [
    "CATEGORIES",
    "DEFAULT_THETA_E_DEG",
    "DEFAULT_THETA_H_DEG",
    "RULES",
    "MotionRule",
    "PhraseBook",
    "move_category",
    "path_categories",
]
