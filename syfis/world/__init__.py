"""The Matterport3D / R2R world as the simulator would report it (docs/design.md §2), read from plain files.

``geometry`` (headings, elevations, the 36 views, pointIds: pure numpy), ``graph`` (connectivity graphs,
candidates, shortest paths, agent views), ``views`` (the view-image folder layout), ``episodes`` (R2R-schema
trajectory files and FG-R2R, checked against the graphs).

The floor of the domain packages: it may import only the utilities (``syfis.io``, ``syfis.runtime``,
``syfis.errors``, ``syfis.counts``) and imports ``syfis.io.jsonio`` and ``syfis.errors``; the feature
readers, the data dir, navigation and everything above stand on it.
"""
