"""Typed configuration of the benchmark suite: which suites, latencies, data, training budget, models.

``SuiteConfig`` is everything ``letvic benchmark`` needs; ``ModelEntry`` describes one model of the
suite (where its checkpoint lives and how to train it). No registry: the model list is the plain
function :func:`letvic.suite.models.model_entries`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from pathlib import Path

from letvic.errors import ConfigError
from letvic.sim.config import SimConfig
from letvic.sim.config import preset as sim_preset

#: where shipped checkpoints live (package data); the same folder as ``letvic.engine.demo.ASSETS``
ASSETS = Path(__file__).resolve().parents[1] / "assets" / "models"


class Suite(enum.Enum):
    """One experiment of the paper: LATENCY (Table I), CEC (Table III), SPARSE (Table II)."""

    LATENCY = "latency"
    CEC = "cec"
    SPARSE = "sparse"

    @classmethod
    def parse_list(cls, text: str) -> tuple[Suite, ...]:
        """``"latency"``, ``"cec,sparse"`` or ``"all"`` -> suites in table order."""
        names = [t.strip() for t in text.split(",") if t.strip()]
        if names == ["all"]:
            return (cls.LATENCY, cls.CEC, cls.SPARSE)
        out = []
        for n in names:
            try:
                out.append(cls(n))
            except ValueError:
                raise ConfigError(f"--suite: {n!r} is not one of {[s.value for s in cls] + ['all']}") from None
        if not out:
            raise ConfigError("--suite: expected at least one of latency, cec, sparse, all")
        return tuple(out)


class ModelKind(enum.Enum):
    """How a checkpoint is run: LETVIC (LET-VIC / LET-V, ``track_dataset``), POINTPILLARS, FFNET or
    V2VNET (+ AB3DMOT), or LETVIC_AB3DMOT (a LET-VIC checkpoint's own per-frame detections tracked by
    AB3DMOT: :class:`letvic.baselines.letvic_detector.LETVICDetector` through ``detect_and_track``)."""

    LETVIC = "letvic"
    POINTPILLARS = "pointpillars"
    LETVIC_AB3DMOT = "letvic_ab3dmot"
    FFNET = "ffnet"
    V2VNET = "v2vnet"

    @property
    def tracked_by_ab3dmot(self) -> bool:
        """True when the model's per-frame detections are tracked by AB3DMOT
        (:func:`letvic.baselines.pipeline.detect_and_track`), not by the model itself."""
        return self is not ModelKind.LETVIC


class DataKind(enum.Enum):
    """Which dataset of the suite: the main one (``benchmark`` preset or ``--data``), the same scenes
    without calibration error (CEC upper bound), or the ``sparse`` preset."""

    MAIN = "main"
    CLEAN = "clean"
    SPARSE = "sparse"


@dataclass(frozen=True)
class ModelEntry:
    """One model of the suite.

    Attributes:
        name: the ``--models`` name and the folder name of its track and cost stages; also the
            checkpoint stem and the training run folder, unless ``weights_of`` names another entry.
        display: the table name ("LET-VIC", "PointPillars (early) + AB3DMOT").
        kind: how it is run.
        suite: the suite whose table it belongs to.
        checkpoint: the shipped weights (``src/letvic/assets/models/<train_name>.safetensors``).
        train_preset: the preset ``--train`` trains it from (``TrainConfig.for_preset``, or
            ``TrainConfig.for_pointpillars`` with ``fusion`` for PointPillars, ``for_ffnet`` (stage 1) /
            ``for_v2vnet`` for FFNet / V2VNet).
        train_overrides: ``--set`` overrides on top of the preset ("model.use_infrastructure=false").
        train_data: the dataset whose train split it is trained on.
        fusion: PointPillars fusion mode ("vehicle", "early", "intermediate", "late"); "" for LET-VIC.
        weights_of: the name of the entry whose checkpoint this one runs ("": its own). An entry that
            runs another's weights differently (``letvic_small_ab3dmot`` runs ``letvic_small``'s)
            shares its checkpoint file and its suite training run: ``--train`` trains it once.
    """

    name: str
    display: str
    kind: ModelKind
    suite: Suite
    checkpoint: Path
    train_preset: str = "small"
    train_overrides: tuple[str, ...] = ()
    train_data: DataKind = DataKind.MAIN
    fusion: str = ""
    weights_of: str = ""

    @property
    def train_name(self) -> str:
        """The model whose weights this entry runs: its checkpoint stem and the suite's training run
        folder (``out/train/<train_name>/``)."""
        return self.weights_of or self.name

    def train_config(self, extra_overrides: tuple[str, ...] = (), time_budget_s: float = 0.0, threads: int = 0,
                     device: str = "auto"):
        """The :class:`~letvic.engine.trainer.TrainConfig` that trains this model.

        Raises:
            ConfigError: an override the trainer does not know (e.g. a PointPillars key before that
                architecture exists in the trainer).
        """
        from letvic.engine.trainer import TrainConfig

        overrides = list(self.train_overrides) + list(extra_overrides)
        if self.kind is ModelKind.POINTPILLARS:
            cfg = TrainConfig.for_pointpillars(self.train_preset, self.fusion, overrides)
        elif self.kind is ModelKind.FFNET:  # stage 1 only (docs/baselines.md gives the two-stage recipe)
            cfg = TrainConfig.for_ffnet(self.train_preset, "fusion", overrides)
        elif self.kind is ModelKind.V2VNET:
            cfg = TrainConfig.for_v2vnet(self.train_preset, overrides)
        else:
            cfg = TrainConfig.for_preset(self.train_preset, overrides)
        return replace(cfg, time_budget_s=float(time_budget_s), threads=int(threads), device=device)


@dataclass(frozen=True)
class SuiteConfig:
    """Everything one ``letvic benchmark`` run needs.

    Attributes:
        data: an SPD root for the latency and CEC suites (None: simulate ``benchmark_sim`` into out/data).
        out: output folder (data/, train/, track/, cost/, visual/, plots/, results.json, results.md).
        suites: the suites to run.
        latencies_ms: infrastructure delays (milliseconds; frames = round(ms / frame interval)).
        split: the split tracked and evaluated.
        train: train missing checkpoints (else their rows say "not available (run with --train)").
        budget_min: training wall-time budget per model (minutes; the trainer fits its schedule to it).
        device: "auto", "cpu", "cuda".
        threads: torch threads (0: torch's default).
        models: restrict to these model names or display names (empty: all).
        clean_data: the ``data`` scenes without calibration error (CEC upper bound); simulated when
            ``data`` is None, else the upper-bound columns are not available unless given.
        sparse_data: a V2X-Sim 2.0 or SPD root for the sparse suite (None: simulate ``sparse_sim`` into out/data).
        benchmark_sim, sparse_sim: the simulator configs used when simulating.
        preset: the model preset the suite's models are trained from ("small"; "tiny" in tests).
        train_overrides: extra ``--set`` overrides for every training run (tests: "max_iters=1").
        visual_frames: frames of the first sequence drawn in the visual comparison (0: none).
        cost_frames: consecutive frames run for the cost table's time and peak memory.
        assets: the folder holding the shipped checkpoints.
        progress: tqdm bars.
    """

    data: Path | None = None
    out: Path = Path("benchmark_out")
    suites: tuple[Suite, ...] = (Suite.LATENCY, Suite.CEC, Suite.SPARSE)
    latencies_ms: tuple[int, ...] = (0, 100, 200, 300)
    split: str = "val"
    train: bool = False
    budget_min: float = 60.0
    device: str = "auto"
    threads: int = 0
    models: tuple[str, ...] = ()
    clean_data: Path | None = None
    sparse_data: Path | None = None
    benchmark_sim: SimConfig = field(default_factory=lambda: sim_preset("benchmark"))
    sparse_sim: SimConfig = field(default_factory=lambda: sim_preset("sparse"))
    preset: str = "small"
    train_overrides: tuple[str, ...] = ()
    visual_frames: int = 8
    cost_frames: int = 12
    assets: Path = ASSETS
    progress: bool = True

    def __post_init__(self) -> None:
        if not self.latencies_ms or any(int(x) < 0 for x in self.latencies_ms):
            raise ConfigError(f"latencies_ms must be non-negative milliseconds, got {self.latencies_ms}")
        if self.budget_min < 0:
            raise ConfigError(f"budget_min must be >= 0 minutes, got {self.budget_min}")
        if not self.suites:
            raise ConfigError("suites: expected at least one of latency, cec, sparse")

    @property
    def clean_sim(self) -> SimConfig:
        """The benchmark scenes without calibration error (same seed: the same scenes and GT)."""
        return self.benchmark_sim.replace(calib_error_m=0.0, calib_error_deg=0.0)


def parse_latencies(text: str) -> tuple[int, ...]:
    """``"0,100,200,300"`` -> (0, 100, 200, 300); raises ConfigError naming the bad value."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            value = int(part)
        except ValueError:
            raise ConfigError(f"--latencies: {part!r} is not an integer number of milliseconds") from None
        if value < 0:
            raise ConfigError(f"--latencies: {value} ms is negative")
        out.append(value)
    if not out:
        raise ConfigError("--latencies: expected comma-separated milliseconds, e.g. 0,100,200,300")
    return tuple(dict.fromkeys(out))
