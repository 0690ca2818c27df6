"""The ``syfis`` command line: one module per verb, assembled in :mod:`cli.app`."""
