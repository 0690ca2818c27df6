"""The sample world's R4R and R2R-Last files, derived from its R2R files exactly as `syfis derive` does."""

from __future__ import annotations

from syfis.data.datadir import DataDir
from syfis.derive.fg import fg_r4r_records, write_fg_r4r
from syfis.derive.r2r_last import derive_r2r_last, write_r2r_last
from syfis.derive.r4r import derive_r4r, read_r2r_for_r4r, write_r4r
from syfis.io.jsonio import read_json
from syfis.world.episodes import read_fgr2r

R4R_SPLITS = ("train", "val_seen", "val_unseen")  # the test split has no full paths to join


def write_derived(data: DataDir) -> None:
    """r4r/R4R_<split>.json (+ FGR4R where FG-R2R exists) and r2r_last/R2R-Last_<split>.json."""
    graphs = data.graphs()
    for split in data.splits():
        if split in R4R_SPLITS:
            r2r = read_r2r_for_r4r(data.r2r_file(split), graphs)
            records = derive_r4r(r2r, graphs).records
            write_r4r(records, data.r4r_file(split))
            if data.fgr2r_file(split).is_file():
                fg, _ = read_fgr2r(data.fgr2r_file(split))
                paths = {str(r["path_id"]): r["path"] for r in r2r}
                write_fg_r4r(fg_r4r_records(records, fg, paths), data.fgr4r_file(split))
        write_r2r_last(derive_r2r_last(read_json(data.r2r_file(split))), data.r2r_last_file(split))
