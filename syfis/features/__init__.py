"""Per-view visual features as the models read them: ``stores`` (the HDF5 / R2R-TSV feature files, the angle
feature) and ``vision_stack`` (importing torchvision / open_clip with a plain error when the pair is broken).

Imports the world's geometry and the utilities. Writing feature files from images or annotations is
``syfis.encode``, which stands above the landmark detectors.
"""
