"""The pre-trained BERT text model (docs/design.md §7-8): its own part, which the agent and the translator
both read ("the pre-trained BERT representation" of the paper).

``syfis.text.config`` (the text-model sizes), ``syfis.text.bert`` (embeddings and BERT layers),
``syfis.text.vocab`` (the project's word vocabulary), ``syfis.text.tokenizer`` (word and WordPiece
tokenizers), ``syfis.text.pretrained`` (PREVALENT / Recurrent-VLN-BERT weight files and key names),
``syfis.text.encoder`` (the frozen text encoder the translator is pre-trained on).
Heavy imports (torch) live in ``bert``, ``pretrained`` and ``encoder``; the others have no torch dependency.
The agent and the translator import this package; it imports neither.
"""
