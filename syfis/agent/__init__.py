"""The VLN-Trans navigation agent (docs/design.md §8): Recurrent VLN-BERT, pre-trained translator in the loop.

Heavy imports (torch) live in the submodules: ``syfis.agent.model``, ``syfis.agent.train``,
``syfis.agent.evaluate``. Its BERT text model (layers, tokenizers, pre-trained weights) is
``syfis.text``, which the translator reads too.
"""
