"""Per-view visual features as the models read them: ``stores`` (the HDF5 / R2R-TSV feature files, the angle
feature) and ``vision_stack`` (importing torchvision / open_clip with a plain error when the pair is broken).

May import the world and the utilities; imports ``syfis.world.geometry`` and ``syfis.errors``. Encoding
images into feature files is ``syfis.encode``, which stands above the landmark detectors.
"""
