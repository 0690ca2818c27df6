"""The Matterport3D / R2R world as the simulator would report it (docs/design.md §2), read from plain files.

``geometry`` (headings, elevations, the 36 views, pointIds: pure numpy), ``graph`` (connectivity graphs,
candidates, shortest paths, agent views), ``views`` (the view-image folder layout), ``episodes`` (R2R-schema
trajectory files and FG-R2R, checked against the graphs).
Imports only ``syfis.io`` and ``syfis.errors``: everything else stands on this floor.
"""
