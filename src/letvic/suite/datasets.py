"""The suite's datasets: simulated (cached by their simulator config) or given roots (V2X-Seq-SPD, or
V2X-Sim 2.0 for ``--sparse-data``: the paper's Table II data set; the format is detected).

- MAIN: ``--data`` or the ``benchmark`` preset simulated into ``out/data/benchmark``;
- CLEAN: the MAIN scenes without calibration error (``calib_error_m = calib_error_deg = 0``, same
  seed: the simulator draws every error whatever its magnitude, so scenes, motion and GT stay the
  same - checked here frame by frame), the CEC suite's upper bound. For a given ``--data`` written
  by the simulator its recorded config (``letvic_simulation.json``) is re-simulated without error;
  real data needs ``--clean-data``;
- SPARSE: ``--sparse-data`` (an SPD or a V2X-Sim 2.0 root) or the ``sparse`` preset simulated into
  ``out/data/sparse``.

Each dataset carries a ``key`` (its simulator config hash, or a given root's path + data_info
stamp) that downstream stage keys include, so re-simulating invalidates what was computed on it.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.suite.cache import (CacheEntryError, StageLog, entry_object, entry_text, is_fresh, mark_done, read_cached,
                                stage_key)
from letvic.suite.config import DataKind, SuiteConfig

SIMULATE_VERSION = 1
GT_CHECK_VERSION = 1


@dataclass(frozen=True)
class SuiteDataset:
    """One dataset of the suite.

    Attributes:
        kind: its role. root: the root (None when not available). key: identity hash for stage keys.
        simulated: written by the suite. reason: why it is not available ("" when it is).
        data_format: "V2X-Seq-SPD" (also every simulated root) or "V2X-Sim 2.0".
    """

    kind: DataKind
    root: Path | None
    key: str
    simulated: bool = False
    reason: str = ""
    data_format: str = "V2X-Seq-SPD"

    @property
    def available(self) -> bool:
        return self.root is not None and not self.reason


def given_root_key(root: Path) -> str:
    """Key of a user-given root: its resolved path and the size / mtime of its index files (SPD's
    data_info and split files; a V2X-Sim root's tables, which an SPD root does not have)."""
    from letvic.data.v2xsim_tables import REQUIRED_TABLES, table_folders

    stamps = {}
    rels = ["cooperative/data_info.json", "cooperative-split-data-spd.json", "vehicle-side/data_info.json",
            "infrastructure-side/data_info.json"]
    rels += [f"{d.name}/{t}.json" for d in table_folders(root) for t in REQUIRED_TABLES]
    for rel in rels:
        p = root / rel
        stamps[rel] = [p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else None
    return stage_key("data", 1, root=str(root.resolve()), stamps=stamps)


def recorded_sim_config(root: Path):
    """The :class:`~letvic.sim.config.SimConfig` a simulated root was written with (its
    ``letvic_simulation.json``), or None for real data or a record this version cannot read."""
    from letvic.errors import LetvicError
    from letvic.overrides import from_dict
    from letvic.sim.config import SimConfig
    from letvic.sim.simulate import PROVENANCE_FILE

    record = root / PROVENANCE_FILE
    if not record.is_file():
        return None
    try:
        return from_dict(SimConfig, json.loads(record.read_text(encoding="utf-8"))["config"])
    except (LetvicError, ValueError, KeyError, TypeError):
        return None


def simulated_dataset(kind: DataKind, root: Path, sim, log: StageLog, progress: bool) -> SuiteDataset:
    """Simulate ``sim`` (a :class:`~letvic.sim.config.SimConfig`) into ``root`` unless its key is there."""
    from letvic.overrides import to_dict

    key = stage_key("simulate", SIMULATE_VERSION, config=to_dict(sim))
    what = f"{kind.value} -> {root}"
    if is_fresh(root, "simulate", key):
        log.cached("simulate", what)
        return SuiteDataset(kind, root, key, simulated=True)
    from letvic.sim.simulate import simulate

    start = time.perf_counter()
    if root.exists():
        shutil.rmtree(root)  # a stale simulation of another config (the suite owns out/data/)
    simulate(root, sim, progress=progress)
    mark_done(root, "simulate", key, config=to_dict(sim))
    log.ran("simulate", what, start)
    return SuiteDataset(kind, root, key, simulated=True)


def same_ground_truth(root_a: Path, root_b: Path, split: str) -> tuple[bool, str]:
    """Whether two roots have the same frames and cooperative GT on ``split`` (boxes, classes, ids).

    Returns (identical, a description of the first difference or "").
    """
    from letvic.data.formats import open_dataset

    a, b = open_dataset(root_a, split=split), open_dataset(root_b, split=split)
    if a.frame_ids != b.frame_ids:
        return False, f"frame ids differ ({len(a)} vs {len(b)} frames)"
    for i in range(len(a)):
        ga, gb = a.get(i, load_points=False).gt, b.get(i, load_points=False).gt
        fid = a.frame_ids[i]
        if len(ga) != len(gb):
            return False, f"frame {fid}: {len(ga)} vs {len(gb)} GT boxes"
        for name in ("center", "size", "yaw"):
            if not np.allclose(getattr(ga.boxes, name), getattr(gb.boxes, name), atol=1e-6):
                return False, f"frame {fid}: GT box {name} differs"
        if list(ga.track_id) != list(gb.track_id) or list(ga.class_name) != list(gb.class_name):
            return False, f"frame {fid}: GT track ids or classes differ"
    return True, ""


def _parse_gt_check(obj) -> tuple[bool, str]:
    """(identical, why) of a ``gt_check.json``; :class:`CacheEntryError` unless ``identical`` is a boolean
    and ``why`` a string."""
    result = entry_object(obj, ("identical", "why"))
    if not isinstance(result["identical"], bool):
        raise CacheEntryError(f"'identical': expected true or false, got {result['identical']!r}")
    return result["identical"], entry_text(result, "why")


def checked_same_ground_truth(main: SuiteDataset, clean: SuiteDataset, split: str, folder: Path,
                              log: StageLog) -> tuple[bool, str]:
    """:func:`same_ground_truth` of two suite datasets, cached in ``folder`` by both dataset keys."""
    key = stage_key("gt_check", GT_CHECK_VERSION, main=main.key, clean=clean.key, split=split)
    record = folder / "gt_check.json"
    what = f"clean GT == main GT on {split}"
    if is_fresh(folder, "gt_check", key, log) and (cached := read_cached(record, "check", log, _parse_gt_check)):
        log.cached("check", f"{what}: {cached[0]}")
        return cached
    start = time.perf_counter()
    identical, why = same_ground_truth(main.root, clean.root, split)
    folder.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps({"identical": identical, "why": why}))
    mark_done(folder, "gt_check", key, main=str(main.root), clean=str(clean.root), split=split)
    log.ran("check", f"{what}: {identical}", start)
    return identical, why


def _given_or_simulated(kind: DataKind, given, folder: Path, sim_cfg, log: StageLog, progress: bool) -> SuiteDataset:
    """The user's root for ``kind`` when one was given (its format checked now, so that a wrong root is
    a named error before any stage runs), else the simulated one in ``folder`` (cached)."""
    if given is not None:
        from letvic.data.formats import detect_format

        root = Path(given)
        fmt = detect_format(root)
        return SuiteDataset(kind, root, given_root_key(root), data_format=fmt.value)
    return simulated_dataset(kind, folder, sim_cfg, log, progress)


def prepare_datasets(cfg: SuiteConfig, needed: set[DataKind], log: StageLog) -> dict[DataKind, SuiteDataset]:
    """The datasets the chosen suites need (simulating the missing ones, cached)."""
    out: dict[DataKind, SuiteDataset] = {}
    data_dir = cfg.out / "data"
    if DataKind.MAIN in needed or DataKind.CLEAN in needed:
        out[DataKind.MAIN] = _given_or_simulated(DataKind.MAIN, cfg.data, data_dir / "benchmark", cfg.benchmark_sim,
                                                 log, cfg.progress)
    if DataKind.CLEAN in needed:
        if cfg.clean_data is not None:
            root = Path(cfg.clean_data)
            clean = SuiteDataset(DataKind.CLEAN, root, given_root_key(root))
        elif cfg.data is None:
            clean = simulated_dataset(DataKind.CLEAN, data_dir / "benchmark_noerror", cfg.clean_sim, log, cfg.progress)
        elif (recorded := recorded_sim_config(Path(cfg.data))) is not None:
            clean = simulated_dataset(DataKind.CLEAN, data_dir / "data_noerror",
                                      recorded.replace(calib_error_m=0.0, calib_error_deg=0.0), log, cfg.progress)
        else:
            clean = SuiteDataset(DataKind.CLEAN, None, "", reason="no error-free copy of --data (give --clean-data)")
        if clean.root is not None:
            identical, why = checked_same_ground_truth(out[DataKind.MAIN], clean, cfg.split, cfg.out / "data", log)
            if not identical:
                hint = ("; was --data written by an older simulator? re-simulate it, or give --clean-data"
                        if cfg.data is not None and cfg.clean_data is None else "")
                clean = SuiteDataset(DataKind.CLEAN, clean.root, clean.key, clean.simulated,
                                     reason=f"its GT differs from the main data ({why}){hint}")
        out[DataKind.CLEAN] = clean
    if DataKind.SPARSE in needed:
        out[DataKind.SPARSE] = _given_or_simulated(DataKind.SPARSE, cfg.sparse_data, data_dir / "sparse",
                                                   cfg.sparse_sim, log, cfg.progress)
    return out
