"""What a long run needs around its algorithm: ``checkpointing`` (safe weights, atomic saves), ``interrupts``
(Ctrl-C ends with a resumable checkpoint), ``tracking`` (log.jsonl, TensorBoard, W&B), ``progress`` (bars on a
terminal, lines in a log), ``devices`` (the ``--device`` rule), ``distributed`` (torchrun set-up) and
``determinism`` (seeded streams keyed by stable digests).

Imports only ``syfis.errors``; every layer above may use it.
"""
