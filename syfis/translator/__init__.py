"""The VLN-Trans translator (docs/design.md §7): model, SIG + DSL pre-training on SyFiS shards, evaluation.

Heavy imports (torch) live in the submodules; import them directly:
``from syfis.translator.model import Translator``,
``from syfis.translator.checkpoint import load_translator``.
"""
