"""The run archive: MCAP files written live by the loop's recorder, read back as numpy arrays.

    from bench.record import McapRecorder, open_archive, export, recover, import_robot
    McapRecorder(path, metadata)          # a bench.loop listener (docs/recording.md)
    open_archive(path)                    # -> Archive: channels(), channel(ref), frames(), events(),
                                          #    metadata, to_run_record(), partial
    open_run(run_dir, allow_partial=False)  # -> RunData: a run folder's whole record, or refused
    export(archive, group, out.csv|.parquet)
    recover(broken.mcap, out.mcap)        # a cut-short archive -> a whole, indexed one
    import_robot(log.csv, mapping.toml, out.mcap, current=escon.csv)
"""

from bench.lazy import lazy_names

# name -> its module, imported when first used: a run loads the recorder alone (not the reader
# and the `mcap` package it reads with)
_HOMES = {"McapRecorder": "recorder", "ArchiveWriteError": "sink",
          **{n: "reader" for n in ("Archive", "ArchiveError", "PartialDataError", "RunData",
                                   "load_run", "open_archive", "open_run")}}


__getattr__, __dir__ = lazy_names(__name__, _HOMES, globals())


def export(archive_path, channel_group: str, out_path, *, allow_partial: bool = False):
    from bench.record.export import export as _export
    return _export(archive_path, channel_group, out_path, allow_partial=allow_partial)


def recover(in_path, out_path):
    from bench.record.recover import recover as _recover
    return _recover(in_path, out_path)


def import_robot(log_path, mapping_path, out_path, current=None):
    from bench.record.robot_import import import_robot as _imp
    return _imp(log_path, mapping_path, out_path, current=current)


__all__ = ["McapRecorder", "Archive", "ArchiveError", "ArchiveWriteError", "PartialDataError",
           "RunData", "load_run", "open_archive", "open_run",
           "export", "recover", "import_robot"]
