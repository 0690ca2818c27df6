"""Plain file utilities with no knowledge of VLN: ``jsonio`` (strict JSON reading and finite writing),
``atomicfile`` (write-then-rename, so a partial file is never taken for a complete one), ``hashing`` (stable
digests of files and values), ``configfile`` (frozen configs with presets and a checked ``from_dict``) and
``resources`` (where ``vocab/`` lives once installed).

Imports only ``syfis.errors``; every layer above may use it.
"""
