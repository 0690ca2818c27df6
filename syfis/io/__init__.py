"""Plain file utilities with no knowledge of VLN: ``jsonio`` (strict JSON reading and finite writing),
``atomicfile`` (write-then-rename, so a partial file is never taken for a complete one), ``owners`` (which
entries of an output folder a verb wrote, so that it never replaces the user's), ``hashing`` (sha256 of
files: shard checksums, download checks), ``configfile`` (frozen configs with presets and a checked
``from_dict``) and ``resources`` (where ``vocab/`` lives once installed; reading stoplists).

May import only ``syfis.errors`` and ``syfis.counts`` (not ``syfis.runtime``, its sibling); imports
``syfis.errors``. Every layer above may use it.
"""
