"""Writing per-view feature files (the layout ``syfis.features.stores`` reads), the ``syfis features``
verb's library: ``images`` encodes view images or CLIP embeddings with CLIP / ResNet-152.

Stands above ``syfis.landmarks`` (it reuses the CLIP loader and image pipeline there);
nothing below imports it.
"""
