"""What a long run needs around its algorithm: ``checkpointing`` (safe weights, atomic saves, RNG states),
``interrupts`` (Ctrl-C ends with a resumable checkpoint), ``tracking`` (TensorBoard event files beside
``log.jsonl``, W&B), ``progress`` (bars on a terminal, lines in a log), ``devices`` (the ``--device`` rule),
``distributed`` (torchrun set-up) and ``determinism`` (seeded streams keyed by stable digests).

May import only ``syfis.errors`` and ``syfis.counts`` (not ``syfis.io``, its sibling); imports
``syfis.errors``. Every layer above may use it.
"""
