"""Navigating a graph as an R2R agent does, with no simulator: ``episodes`` (the instructions an agent
follows, read and checked, with their FG-R2R sub-instruction alignment; ``load_split``), ``env`` (the batched
environment: candidates, teacher actions, STOP) and ``metrics`` (SR, SPL, nDTW, CLS, ... one function per
definition).

May import the data dir and everything below it; imports the world, the data dir (``load_split``), the
feature readers, ``syfis.text.vocab`` (instruction words) and the utilities. Never a model or a training
loop (they are layers above), so evaluation can stand on it alone.
"""
