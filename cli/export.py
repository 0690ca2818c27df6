"""`syfis export` — a built SyFiS split or an R2R / R4R / R2R-Last file in HAMT, DUET or FG-R2R's layout."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, open_data_dir, overwrite_option


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        fmt: str = typer.Argument(..., metavar="FORMAT", help="hamt, duet or fgr2r."),
        split: str = typer.Option(..., "--split", help="Split to export (train, val_seen, val_unseen, ...)."),
        out: Path = typer.Option(..., "--out", help="Folder to write (the agent's annotation dir)."),
        data: Path = typer.Option(
            None, "--data", help="A built SyFiS dataset (OUT of `syfis build`): export its --split."
        ),
        data_dir: Path = typer.Option(
            None, "--data-dir", help="Data dir whose --dataset file to export (default: the sample world)."
        ),
        dataset: str = typer.Option(
            None, "--dataset", show_default=False,
            help="r2r (default), r4r or r2r-last: the episode file of --data-dir (not with --data).",
        ),
        episodes: Path = typer.Option(
            None, "--episodes", help="An R2R-schema file to export in --dataset's place (its layout name)."
        ),
        vocab: Path = typer.Option(
            None, "--vocab",
            help="BERT vocab.txt (bert-base-uncased, the one PREVALENT ships) for the token ids HAMT and "
                 "DUET read (instr_encodings); not needed for fgr2r.",
        ),
        overwrite: bool = overwrite_option("export's own earlier file in --out with other bytes"),
    ) -> None:
        """Write the layout another agent's loader reads (docs/data.md "Export")."""
        from syfis.errors import SyfisError
        from syfis.export import FORMATS, SOURCES, out_name
        from syfis.io.owners import check_replaceable, record_owners, unless_changed

        fmt = fmt.lower()
        if fmt not in FORMATS:
            raise SyfisError(f"FORMAT {fmt!r}: use {', '.join(FORMATS)}")
        if data is not None and (data_dir is not None or episodes is not None):
            raise SyfisError("--data (a SyFiS build) exports its own split: drop --data-dir / --episodes")
        if data is not None and dataset is not None:
            raise SyfisError(f"--dataset {dataset} chooses the episode file of --data-dir; --data (a SyFiS "
                             "build) exports its own split: drop one of them")
        dataset = dataset or "r2r"
        source = "syfis" if data is not None else dataset
        if source not in SOURCES:
            raise SyfisError(f"--dataset {dataset!r}: use r2r, r4r or r2r-last")
        name = out_name(fmt, source, split)  # an impossible pair fails before any reading
        target = check_replaceable(out, name, "export")
        if fmt != "fgr2r" and vocab is None:
            raise SyfisError(f"{fmt} reads BERT token ids (instr_encodings): pass --vocab vocab.txt of "
                             "bert-base-uncased (the one that comes with PREVALENT's weights)")
        records, fg = _read(source, split, data, data_dir, dataset, episodes)
        if fmt == "fgr2r":
            from syfis.export import with_fg

            records = with_fg(records, *fg)
        else:
            from syfis.export import with_encodings
            from syfis.text.tokenizer import WordPieceTokenizer

            records = with_encodings(records, WordPieceTokenizer.from_file(vocab))
        from syfis.export import write_records

        with unless_changed(target, "--out", overwrite=overwrite) as path:  # a rerun's same bytes: fine
            write_records(records, path)
        record_owners(out, "export", [name])
        n = sum(len(r["instructions"]) for r in records)
        console.print(f"{len(records):,} paths, {n:,} instructions -> {target}", highlight=False)


def _read(source: str, split: str, data: Path | None, data_dir: Path | None, dataset: str,
          episodes: Path | None):
    """(records, (sub-instructions, chunks) or None) of the source."""
    from syfis.errors import DataError
    from syfis.export import check_records, r2r_last_fg, syfis_trajectories
    from syfis.io.jsonio import read_json

    if source == "syfis":
        from syfis.dataset import load_info
        from syfis.export import read_steps

        info = load_info(data, missing_ok=True)
        entry = info.splits.get(split) if info is not None else None
        if entry is None:
            raise DataError(data, split, f"no split {split!r} in this SyFiS build (splits: "
                            f"{', '.join(info.splits) if info is not None else 'none: no meta/info.json'})")
        file = entry.input_path("trajectories", data)
        if file is None or not file.is_file():
            raise DataError(data, split, f"the trajectory file the split was built from is missing ({file})",
                            "export on the machine that built it, or rebuild the split")
        built = syfis_trajectories(read_steps(data, split), read_json(file))
        if built.no_rows or built.uncovered_steps:
            from syfis.cli.common import err_console

            err_console.print(f"[yellow]{built.no_rows:,} trajectories without rows left out; "
                              f"{built.uncovered_steps:,} steps without a row are covered by the previous "
                              "sub-instruction[/]", highlight=False)
        check_records(built.records, file)
        return built.records, (built.subs, built.chunks)
    file = episodes if episodes is not None else _episodes_file(open_data_dir(data_dir), dataset, split)
    records = read_json(file)
    if not isinstance(records, list):
        raise DataError(file, "", "not an R2R-schema list of records")
    check_records(records, file)
    return records, (r2r_last_fg(records) if source == "r2r-last" else None)


def _episodes_file(data, dataset: str, split: str) -> Path:
    """The data dir's ``dataset`` file of ``split``; a missing one names the splits that have one."""
    from syfis.errors import DataError

    file = data.episodes_file(dataset, split)
    if not file.is_file():
        have = [s for s in data.splits() if data.episodes_file(dataset, s).is_file()]
        derive = "" if dataset == "r2r" else f"; make it with `syfis derive {dataset} --split {split}`"
        raise DataError(file, "", f"no {dataset} file for split {split!r} (splits with one: "
                        f"{', '.join(have) or 'none'}{derive})")
    return file
