"""The user's data dir: where each public file lives (``datadir``), fetching it (``download`` with its
sha256 ``manifest``) and checking every file in it (``validate``: file, record, reason).

May import ``syfis.text``, ``syfis.dataset``, ``syfis.features``, the world and the utilities; imports the
world (graphs, geometry), the feature readers (``validate`` opens feature files), ``syfis.io`` and
``syfis.errors``. Navigation, the stages and the models above read a data dir through
:class:`syfis.data.datadir.DataDir`.
"""
