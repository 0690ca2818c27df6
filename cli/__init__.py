"""The ``syfis`` command line: one module per verb, assembled in :mod:`syfis.cli.app`."""
