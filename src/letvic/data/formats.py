"""Which data set a root holds - V2X-Seq-SPD or V2X-Sim 2.0 - and the reader that opens it.

``letvic ... --data ROOT`` accepts either; :func:`open_dataset` is the one entry point the commands
and the benchmark suite use. Detection looks only at names on disk:

- V2X-Seq-SPD: ``vehicle-side/``, ``infrastructure-side/`` or ``cooperative/`` is present; all three
  ``data_info.json`` files must then exist;
- V2X-Sim 2.0: a sub-folder holding ``scene.json`` / ``sample_data.json`` (the table folder,
  ``v2.0-mini`` ...) or a ``sweeps/`` folder is present; the table folder must then hold the nine
  tables of :data:`letvic.data.v2xsim_tables.REQUIRED_TABLES`.

A root with the markers of neither, of both, or with a partial layout is a
:class:`~letvic.errors.DataFormatError` that names what is missing.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Any

from letvic.data.latency import LatencyConvention
from letvic.data.spd_reader import SPDDataset
from letvic.data.spd_writer import COOPERATIVE_DIR, DATA_INFO, SIDE_DIRS
from letvic.data.structures import AgentRole
from letvic.data.v2xsim_reader import V2XSimDataset
from letvic.data.v2xsim_tables import REQUIRED_TABLES, SWEEPS_DIR, find_table_folder, table_folders
from letvic.errors import DataFormatError

#: Either reader (they share the interface the model, baselines, suite and inspect use).
CooperativeDataset = SPDDataset | V2XSimDataset


class DataFormat(enum.Enum):
    """A supported on-disk data set; the value is its name as printed."""

    SPD = "V2X-Seq-SPD"
    V2XSIM = "V2X-Sim 2.0"


def _spd_index_files(root: Path) -> list[str]:
    return [f"{SIDE_DIRS[AgentRole.VEHICLE]}/{DATA_INFO}", f"{SIDE_DIRS[AgentRole.INFRASTRUCTURE]}/{DATA_INFO}",
            f"{COOPERATIVE_DIR}/{DATA_INFO}"]


def detect_format(root: str | Path) -> DataFormat:
    """The data set ``root`` holds (see the module docstring).

    Raises:
        DataFormatError: not a folder, neither layout, both, or a partial one (what is missing named).
    """
    root = Path(root)
    if not root.is_dir():
        raise DataFormatError(root, "dataset root is not a folder")
    spd = [d for d in (*SIDE_DIRS.values(), COOPERATIVE_DIR) if (root / d).is_dir()]
    sim = [d.name + "/" for d in table_folders(root)] + ([SWEEPS_DIR + "/"] if (root / SWEEPS_DIR).is_dir() else [])
    if spd and sim:
        raise DataFormatError(root, f"holds both a V2X-Seq-SPD layout ({', '.join(spd)}) and a V2X-Sim layout "
                                    f"({', '.join(sim)}); point it at one data set")
    if spd:
        missing = [rel for rel in _spd_index_files(root) if not (root / rel).is_file()]
        if missing:
            raise DataFormatError(root, f"a partial V2X-Seq-SPD root ({', '.join(spd)} found): missing "
                                        f"{', '.join(missing)}")
        return DataFormat.SPD
    if sim:
        find_table_folder(root)  # raises naming the missing table folder or tables
        return DataFormat.V2XSIM
    raise DataFormatError(root, "neither a V2X-Seq-SPD root (vehicle-side/, infrastructure-side/, cooperative/ "
                                "with their data_info.json) nor a V2X-Sim 2.0 root (a table folder such as "
                                f"v2.0-mini/ with {', '.join(t + '.json' for t in REQUIRED_TABLES)}, and sweeps/)")


def open_dataset(
    root: str | Path,
    split: str | None = None,
    latency_frames: int = 0,
    latency_ms: float | None = None,
    latency_convention: LatencyConvention = LatencyConvention.LETVIC,
    **options: Any,
) -> CooperativeDataset:
    """The reader of whichever data set ``root`` holds, with the common arguments of both readers.

    ``options`` go to the reader's constructor (``class_mapping``, ``split_file``; V2X-Sim also
    ``vehicle_agent``, ``roadside_agent``, ``validity``, ``version``); :func:`format_of` tells the readers apart.

    Raises:
        DataFormatError: see :func:`detect_format` and the readers.
    """
    fmt = detect_format(root)
    cls = SPDDataset if fmt is DataFormat.SPD else V2XSimDataset
    return cls(root, split=split, latency_frames=latency_frames, latency_ms=latency_ms,
               latency_convention=latency_convention, **options)


def format_of(dataset: Any) -> DataFormat:
    """The :class:`DataFormat` of a reader (one made without :func:`open_dataset` too)."""
    return DataFormat.V2XSIM if isinstance(dataset, V2XSimDataset) else DataFormat.SPD
