"""The user's data dir: where each public file lives (``datadir``), fetching it (``download`` with its
sha256 ``manifest``) and checking every file in it (``validate``: file, record, reason).

Imports the world (``syfis.world``), the feature readers (``syfis.features``) and the utilities; the stages
and the models above read a data dir through :class:`syfis.data.datadir.DataDir`.
"""
