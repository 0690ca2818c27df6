"""Writing per-view feature files (the layouts ``syfis.features.stores`` reads), the ``syfis features``
verb's library: ``images`` encodes every viewpoint's view images with an open_clip model or ResNet-152.

A stage beside the builder, inspect and export (none of which it imports): it may import ``syfis.sample``
and every layer below, and imports the landmark detectors' CLIP loader, image pipeline and embedding
writer, the feature readers (vision stack, TSV writer), ``syfis.world.views``, ``syfis.runtime.progress``
and ``syfis.errors``. Nothing below imports it.
"""
