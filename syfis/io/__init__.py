"""Plain file utilities with no knowledge of VLN: ``jsonio`` (strict JSON reading and finite writing),
``atomicfile`` (write-then-rename, so a partial file is never taken for a complete one), ``owners`` (which
entries of an output folder a verb wrote, so that it never replaces the user's), ``hashing`` (stable
digests of files and values), ``configfile`` (frozen configs with presets and a checked ``from_dict``) and
``resources`` (where ``vocab/`` lives once installed).

Imports only ``syfis.errors``; every layer above may use it.
"""
