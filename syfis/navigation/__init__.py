"""Navigating a graph as an R2R agent does, with no simulator: ``episodes`` (the instructions an agent
follows, read and checked, with their FG-R2R sub-instruction alignment; ``load_split``), ``env`` (the batched
environment: candidates, teacher actions, STOP) and ``metrics`` (SR, SPL, nDTW, CLS, ... one function per
definition).

Imports the world, the data dir, the feature readers, the text vocabulary and the utilities; never a model or
a training loop, so evaluation can stand on it alone.
"""
