"""``letvic train``: the training loop, single process or under torchrun (DistributedDataParallel).

One optimiser step per clip (the release trains 1 sample per GPU): the clip's frames go through
``LETVIC.step`` with the :class:`~letvic.models.criterion.ClipMatcher` as identity assigner, the
clip loss is back-propagated, gradients clipped, AdamW steps, the warm-up cosine schedule advances.
Under torchrun each rank takes its share of clips (DistributedSampler) and DDP averages gradients.

A run folder holds ``config.json`` (the resolved configuration), ``log.jsonl`` + ``tensorboard/``,
``last.safetensors`` + ``last.state.pt`` (weights, and optimiser / scheduler / RNG / data position
for ``--resume``), and ``final.safetensors``. Only rank 0 writes. All writes are atomic.
"""

from __future__ import annotations

import enum
import json
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.utils.data
from torch import nn
from tqdm.auto import tqdm

from letvic.baselines.ffnet.config import FFNetConfig, FFNetStage
from letvic.baselines.ffnet.config import preset as ffnet_preset
from letvic.baselines.pointpillars.config import PointPillarsConfig
from letvic.baselines.pointpillars.config import preset as pointpillars_preset
from letvic.baselines.v2vnet.config import V2VNetConfig
from letvic.baselines.v2vnet.config import preset as v2vnet_preset
from letvic.data.formats import open_dataset
from letvic.engine.checkpoint import (check_state_dict, earlier_stages, init_from_name, load_metadata,
                                     load_training_state, load_weights, save_checkpoint_pair, save_weights)
from letvic.engine.clips import ClipConfig, ClipDataset, ReportingClips, first_item, raise_failure
from letvic.engine.distributed import DistInfo, all_reduce_mean, broadcast_int, init_distributed
from letvic.engine.hardware import hardware_name
from letvic.engine.optim import GATE_KEYS, OptimConfig, build_optimizer, build_scheduler, keep_fused
from letvic.engine.run_log import RunLog
from letvic.errors import ConfigError, DataFormatError, LetvicError
from letvic.models.config import ModelConfig, preset
from letvic.models.criterion import ClipMatcher
from letvic.models.letvic import LETVIC
from letvic.overrides import apply_overrides, from_dict, to_dict


#: state-dict key patterns (regular expressions) that ``init_from`` weights may lack: the modules they name then
#: start from their own initialisation (see :func:`train`)
FRESH_KEYS = (r"^message\.", r"^fine_bev\.infrastructure\.", *GATE_KEYS)


class Architecture(enum.Enum):
    """What ``letvic train`` trains: LET-VIC / LET-V (the ``model`` section), or a tracking-by-detection
    baseline: PointPillars (``pointpillars``), FFNet (``ffnet``) or V2VNet (``v2vnet``), trained frame by
    frame by :class:`letvic.baselines.pointpillars.training.FrameForward` (FFNet's stage FLOW by
    :class:`letvic.baselines.ffnet.training.FlowForward`)."""

    LETVIC = "letvic"
    POINTPILLARS = "pointpillars"
    FFNET = "ffnet"
    V2VNET = "v2vnet"

    @property
    def is_detector(self) -> bool:
        """A per-frame detector validated and run through AB3DMOT (every baseline)."""
        return self is not Architecture.LETVIC


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``letvic train`` needs; ``--set`` overrides any key (e.g. ``model.encoder.num_layers=2``).

    Attributes:
        preset: the model preset the ``model`` section starts from (recorded for the record).
        model: the model configuration.
        architecture: LETVIC (``model``), POINTPILLARS (``pointpillars``), FFNET (``ffnet``) or V2VNET
            (``v2vnet``).
        pointpillars: the PointPillars baseline's configuration (used when ``architecture`` is POINTPILLARS).
        ffnet: the FFNet baseline's configuration (FFNET), its ``stage`` included.
        v2vnet: the V2VNet baseline's configuration (V2VNET).
        clips: clip length, latency set, augmentation.
        optim: optimiser and schedule.
        epochs: passes over the training clips (ignored when ``max_iters`` > 0).
        max_iters: total optimiser steps (0: ``epochs`` x clips per rank).
        train_split / val_split: split names of the SPD root ("" for val: no validation).
        val_every: validate every this many steps (0: only at the end).
        val_latency_frames: infrastructure delay used for validation.
        keep_val_weights: at every intermediate validation also keep the weights as
            ``step<N>.safetensors`` (the step's val record names them): a run whose val peaks half-way keeps
            that model.
        checkpoint_every: write ``last`` every this many steps.
        log_every: write a train log record every this many steps.
        num_workers: DataLoader worker processes.
        time_budget_s: fit the run into this wall time (0: no limit): after ``budget_probe_steps`` steps
            the measured throughput shortens the schedule's horizon so that the cosine completes in time.
        budget_probe_steps: steps timed before the horizon is fitted to the budget.
        init_from: start from these weights (a ``.safetensors`` of the same model configuration) instead
            of a random initialisation - a new schedule on top of a finished run ("" : random init).
        init_backbone_from: initialise only the pillar nets and the trunk from these weights - a
            PointPillars or LET-VIC checkpoint with the same pillar / trunk configuration (the baseline
            of the same preset shares them); see :func:`load_backbone` ("": off).
        freeze_backbone: keep the pillar nets and the SECOND backbone (``trunk.backbone``) fixed - no
            gradients, BatchNorm statistics frozen - so a step back-propagates through the FPN neck
            and what follows only (JDT3D's single-frame stage on a trained detector; with
            ``init_backbone_from``). LET-VIC only.
        freeze_encoder: also keep the whole trunk (FPN neck included) and the BEV encoder fixed, so a step
            back-propagates through the heatmap queries, the fine map, the decoder, its heads and the query
            interaction only - a tracking stage on a trained detector (implies ``freeze_backbone``). LET-VIC only.
        freeze_features: keep what the sides' sampled features are made of fixed - the whole trunk (FPN neck
            included) and, in the BEV encoder, the side / level / time embeddings and every cross-attention's
            value projection - so no gradient reaches a sampled map (the deformable sampling's backward then
            skips its scatter into the maps); the BEV queries, temporal self-attention, sampling offsets and
            weights, output projections, FFNs and everything after the encoder train (implies
            ``freeze_backbone``). LET-VIC only.
        train_only_message: train the message codec (``model.message``) alone: every other module in eval
            mode and without gradients - the codec stage after the model's training (``init_from``).
        message_init_frames: when ``init_from`` has no codec weights (a model trained without one), start the
            codec's bottleneck from the principal components of this many training sweeps' infrastructure maps
            (:mod:`letvic.engine.codec_init`; 0: its random initialisation).
        threads: torch intra-op threads per process (0: torch's default). On a shared CPU, 1 thread
            per process avoids the heavy slow-down of oversubscribed OpenMP threads.
        seed: seeds model init, dropout / query-interaction randomness and the clip draws.
        bf16: bfloat16 autocast for the forward.
        device: "auto", "cpu", "cuda", "cuda:1".
    """

    preset: str = "small"
    model: ModelConfig = field(default_factory=lambda: preset("small"))
    architecture: Architecture = Architecture.LETVIC
    pointpillars: PointPillarsConfig = field(default_factory=lambda: pointpillars_preset("small"))
    ffnet: FFNetConfig = field(default_factory=lambda: ffnet_preset("small"))
    v2vnet: V2VNetConfig = field(default_factory=lambda: v2vnet_preset("small"))
    clips: ClipConfig = field(default_factory=ClipConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    epochs: int = 20
    max_iters: int = 0
    train_split: str = "train"
    val_split: str = "val"
    val_every: int = 0
    val_latency_frames: int = 0
    keep_val_weights: bool = False
    checkpoint_every: int = 200
    log_every: int = 10
    num_workers: int = 2
    time_budget_s: float = 0.0
    budget_probe_steps: int = 30
    init_from: str = ""
    init_backbone_from: str = ""
    freeze_backbone: bool = False
    freeze_encoder: bool = False
    freeze_features: bool = False
    train_only_message: bool = False
    message_init_frames: int = 32
    threads: int = 0
    seed: int = 0
    bf16: bool = False
    device: str = "auto"

    def __post_init__(self) -> None:
        at_least = {"epochs": 0, "max_iters": 0, "val_every": 0, "val_latency_frames": 0, "checkpoint_every": 1,
                    "message_init_frames": 0, "log_every": 1, "num_workers": 0, "budget_probe_steps": 1, "threads": 0, "seed": 0}
        for name, low in at_least.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f"{name}: expected an integer >= {low}, got {value!r}")
        if not (isinstance(self.time_budget_s, (int, float)) and np.isfinite(self.time_budget_s)
                and self.time_budget_s >= 0):
            raise ConfigError(f"time_budget_s: expected a finite number >= 0, got {self.time_budget_s!r}")
        from dataclasses import fields

        from letvic.engine.inference import check_tracking_range

        for f in fields(self.model.tracking):
            check_tracking_range(f"model.tracking.{f.name}", f.name, getattr(self.model.tracking, f.name))
        if self.architecture is Architecture.LETVIC:
            from letvic.models.config import check_model_ranges

            check_model_ranges(self.model)

    @classmethod
    def for_preset(cls, name: str, overrides: list[str] = ()) -> TrainConfig:
        """Defaults for a model preset, then ``--set`` overrides (keys like ``model.decoder.num_queries``)."""
        cfg = cls(preset=name, model=preset(name))
        if name == "tiny":
            cfg = replace(cfg, optim=replace(cfg.optim, lr=1e-3, warmup_iters=10), checkpoint_every=50)
        elif name == "small":
            # trained from scratch: the released x0.1 for a (pretrained) backbone slows it down
            # (docs/training.md "Backbone learning rate")
            cfg = replace(cfg, optim=replace(cfg.optim, lr=1e-3, warmup_iters=100, backbone_lr_mult=1.0))
        return apply_overrides(cfg, list(overrides))

    @classmethod
    def for_pointpillars(cls, name: str, fusion: str = "vehicle", overrides: list[str] = ()) -> TrainConfig:
        """The PointPillars preset ``name`` with ``fusion``: the same-named LET-VIC preset's optimiser and
        schedule, clips of one frame, the whole detector at the full learning rate (it trains from
        scratch: no backbone factor); then ``--set`` overrides."""
        cfg = cls.for_preset(name)
        cfg = replace(cfg, architecture=Architecture.POINTPILLARS, pointpillars=pointpillars_preset(name, fusion),
                      clips=replace(cfg.clips, length=1), optim=replace(cfg.optim, backbone_lr_mult=1.0))
        return apply_overrides(cfg, list(overrides))

    @classmethod
    def for_ffnet(cls, name: str, stage: str = "fusion", overrides: list[str] = ()) -> TrainConfig:
        """FFNet on the PointPillars preset ``name``, trained as PointPillars is (:meth:`for_pointpillars`'s
        optimiser, schedule and one-frame clips) in stage ``fusion``; stage ``flow`` (run with
        ``init_from`` = a stage-1 checkpoint) takes clips of 4 consecutive frames at latency 0 (t0, t1 and
        t2 = t1 + 1 or 2 frames), no augmentation, and validates at 2 frames of latency (at 0 the
        prediction is the map itself); then ``--set`` overrides."""
        cfg = cls.for_pointpillars(name)
        cfg = replace(cfg, architecture=Architecture.FFNET, ffnet=ffnet_preset(name, stage))
        if cfg.ffnet.stage is FFNetStage.FLOW:
            from letvic.engine.augment import AugmentConfig

            cfg = replace(cfg, clips=replace(cfg.clips, length=4, latency_frames=(0,), augment=AugmentConfig.off()),
                          val_latency_frames=2)
        return apply_overrides(cfg, list(overrides))

    @classmethod
    def for_v2vnet(cls, name: str, overrides: list[str] = ()) -> TrainConfig:
        """V2VNet on the PointPillars preset ``name``, trained as PointPillars is (:meth:`for_pointpillars`);
        then ``--set`` overrides."""
        cfg = replace(cls.for_pointpillars(name), architecture=Architecture.V2VNET, v2vnet=v2vnet_preset(name))
        return apply_overrides(cfg, list(overrides))


class ClipForward(nn.Module):
    """The whole clip as one ``forward`` (what DDP wraps): frames through ``step`` -> clip loss."""

    def __init__(self, model: LETVIC) -> None:
        super().__init__()
        self.model = model
        self.matcher = ClipMatcher(model.cfg.loss, model.cfg.num_classes, model.cfg.encoder)

    def forward(self, clip) -> tuple[torch.Tensor, dict[str, float]]:
        self.matcher.start_clip()
        codec = self.model.message
        if codec is not None:
            codec.start_clip()
        state = self.model.initial_state()
        for frame in clip.frames:
            state = self.model.step(frame, state, self.matcher).state
        loss = self.matcher.clip_loss()
        total = loss.total
        rate = None if codec is None else codec.rate()
        if rate is not None:  # the codec's confidence rate term (MessageConfig.rate_weight)
            total = total + codec.cfg.rate_weight * rate
        if codec is not None and not total.requires_grad:  # no frame used the codec (no infrastructure sweep)
            total = total + sum(p.sum() for p in codec.parameters()) * 0.0  # with train_only_message: a zero step
        stats = {"loss_cls": float(loss.cls.sum().detach()), "loss_box": float(loss.box.sum().detach()),
                 "loss_heatmap": loss.heatmap, "loss_offset": loss.offset,
                 "num_gt": float(sum(f.num_gt for f in loss.frames))}
        if rate is not None:
            stats["message_rate"] = float(rate.detach())
        return total, stats


def _build(cfg: TrainConfig, device: torch.device) -> tuple[nn.Module, nn.Module, dict]:
    """The model of ``cfg.architecture``, the forward DDP wraps, and the checkpoint metadata that lets a
    loader rebuild it (``load_model`` reads "model"; ``letvic.baselines.pipeline.load_detector`` reads
    "architecture" and "pointpillars")."""
    if cfg.architecture is Architecture.POINTPILLARS:
        from letvic.baselines.pointpillars.detector import PointPillars
        from letvic.baselines.pointpillars.training import FrameForward

        model = PointPillars(cfg.pointpillars).to(device)
        return model, FrameForward(model), {"architecture": cfg.architecture.value,
                                            "pointpillars": to_dict(cfg.pointpillars)}
    if cfg.architecture is Architecture.FFNET:
        from letvic.baselines.ffnet.detector import FFNet
        from letvic.baselines.ffnet.training import FlowForward
        from letvic.baselines.pointpillars.training import FrameForward

        model = FFNet(cfg.ffnet).to(device)
        forward = FlowForward(model) if cfg.ffnet.stage is FFNetStage.FLOW else FrameForward(model)
        return model, forward, {"architecture": cfg.architecture.value, "ffnet": to_dict(cfg.ffnet)}
    if cfg.architecture is Architecture.V2VNET:
        from letvic.baselines.pointpillars.training import FrameForward
        from letvic.baselines.v2vnet.detector import V2VNet

        model = V2VNet(cfg.v2vnet).to(device)
        return model, FrameForward(model), {"architecture": cfg.architecture.value, "v2vnet": to_dict(cfg.v2vnet)}
    model = LETVIC(cfg.model, bf16=cfg.bf16).to(device)
    return model, ClipForward(model), {"model": to_dict(cfg.model)}


#: the modules :func:`load_backbone` initialises (LET-VIC and PointPillars name them alike)
BACKBONE_MODULES = ("vehicle_pillars", "infrastructure_pillars", "trunk")


def load_backbone(model: nn.Module, path: str | Path) -> list[str]:
    """Copy the pillar nets and the trunk of the checkpoint ``path`` into ``model``; returns the names
    of the model's backbone tensors that kept their initialisation (e.g. an FPN level the source lacks).

    A source without an infrastructure pillar net (PointPillars ``vehicle`` / ``early``) fills the
    model's from its vehicle one. Raises ConfigError when a tensor's shape differs or nothing matches.
    """
    tensors, _ = load_weights(path)
    own = {k: v for k, v in model.state_dict().items() if k.split(".")[0] in BACKBONE_MODULES}
    source = {k: v for k, v in tensors.items() if k.split(".")[0] in BACKBONE_MODULES}
    if not any(k.startswith("infrastructure_pillars.") for k in source):
        source |= {"infrastructure_pillars." + k[len("vehicle_pillars."):]: v for k, v in source.items()
                   if k.startswith("vehicle_pillars.")}
    loaded = {}
    for name, value in source.items():
        if name not in own:
            continue
        if own[name].shape != value.shape:
            raise ConfigError(f"init_backbone_from {path}: {name} has shape {tuple(value.shape)}, the model's "
                              f"{tuple(own[name].shape)} (pillar / trunk configurations differ)")
        loaded[name] = value
    if not loaded:
        raise ConfigError(f"init_backbone_from {path}: no pillar-net or trunk tensor of this model in it")
    model.load_state_dict(loaded, strict=False)
    return sorted(set(own) - set(loaded))


def frozen_modules(model: nn.Module, encoder: bool = False, features: bool = False) -> list[nn.Module]:
    """The modules ``freeze_backbone`` keeps fixed: the pillar nets and the trunk's SECOND backbone; with
    ``encoder`` (``freeze_encoder``) the whole trunk and the BEV encoder too; with ``features``
    (``freeze_features``) the whole trunk and the encoder's cross-attention value projections."""
    mods = [getattr(model, "vehicle_pillars", None), getattr(model, "infrastructure_pillars", None)]
    trunk = getattr(model, "trunk", None)
    enc = getattr(model, "encoder", None)
    if encoder:
        mods += [trunk, enc]
    elif features:
        mods += [trunk] + ([layer.cross_attn.value_proj for layer in enc.layers] if enc is not None else [])
    else:
        mods += [getattr(trunk, "backbone", None)]
    return [m for m in mods if m is not None]


def frozen_parameters(model: nn.Module, features: bool = False) -> list[nn.Parameter]:
    """Parameters outside :func:`frozen_modules` that ``freeze_features`` keeps fixed: the encoder's side,
    level and time embeddings (they are added to the sampled maps)."""
    enc = getattr(model, "encoder", None)
    if not features or enc is None:
        return []
    return [enc.side_embed, enc.level_embed, *enc.time_embed.parameters()]


def set_train_mode(model: nn.Module, cfg: TrainConfig) -> None:
    """``model.train()``, with the ``freeze_backbone`` modules in eval mode and without gradients; with
    ``train_only_message`` every module but the codec so."""
    model.train()
    if cfg.train_only_message:
        model.eval()
        model.requires_grad_(False)
        model.message.train()
        model.message.requires_grad_(True)
    if cfg.freeze_backbone or cfg.freeze_encoder or cfg.freeze_features:
        for module in frozen_modules(model, encoder=cfg.freeze_encoder, features=cfg.freeze_features):
            module.eval()
            module.requires_grad_(False)
        for p in frozen_parameters(model, features=cfg.freeze_features):
            p.requires_grad_(False)


def _rng_state() -> dict:
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state()[1].tolist()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(("MT19937", np.asarray(state["numpy"], dtype=np.uint32), 0, 0, 0.0))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def load_model(path: str | Path, device: torch.device | str = "cpu") -> LETVIC:
    """A model from a weights file written by training (its config travels in the metadata).

    Raises:
        DataFormatError: an unreadable file, NaN / inf weights, a model configuration that does not
            parse, or a missing / unexpected / mis-shaped tensor (each named).
        ConfigError: a PointPillars checkpoint, or metadata without a model configuration.
    """
    tensors, meta = load_weights(path)
    if meta.get("architecture") in {a.value for a in Architecture if a.is_detector}:
        raise ConfigError(f"{path}: a {meta['architecture']} detector checkpoint; track with it via "
                          "`letvic baseline --detector`")
    if "model" not in meta:
        raise ConfigError(f"{path}: checkpoint metadata has no 'model' configuration")
    try:
        cfg = from_dict(ModelConfig, meta["model"])
    except (ValueError, TypeError, KeyError, AttributeError) as exc:  # ConfigError is a ValueError
        raise DataFormatError(path, f"invalid model configuration ({_first_line(exc)})",
                              field="metadata.letvic.model") from None
    try:  # a configuration read from the file that parses but does not build (a negative layer count) is bad input
        model = LETVIC(cfg)
    except (ValueError, TypeError, RuntimeError, ZeroDivisionError, IndexError) as exc:
        raise DataFormatError(path, f"its model configuration does not build ({type(exc).__name__}: "
                              f"{_first_line(exc)})", field="metadata.letvic.model") from None
    check_state_dict(path, tensors, model)
    model.load_state_dict(tensors)
    return model.to(device)


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0][:200] if lines else type(exc).__name__


@dataclass
class TrainResult:
    """What a call of :func:`train` reports (``model`` is the trained model, in train mode)."""

    model: LETVIC
    run_dir: Path
    steps: int
    seconds: float
    losses: list[float]
    final_weights: Path
    val_metrics: dict | None = None


def _validate(model: LETVIC, data: Path, cfg: TrainConfig) -> dict | None:
    """Track the validation split and evaluate it (mAP, AMOTA, AMOTP, MOTA, IDS, ms per frame).

    None when the root has no such split, or it is empty (such a root is simply not validated).
    """
    from letvic.engine.inference import track_dataset
    from letvic.eval.ground_truth import ground_truth_from_spd
    from letvic.eval.metrics import evaluate_detection, evaluate_tracking, summary_json
    from letvic.eval.results import results_from_predictions

    try:
        ds = open_dataset(data, split=cfg.val_split, latency_frames=cfg.val_latency_frames,
                          latency_convention=cfg.clips.latency_convention)
    except LetvicError:
        return None
    if len(ds) == 0:
        return None
    if cfg.architecture.is_detector:
        from letvic.baselines.pipeline import detect_and_track

        run = detect_and_track(model, ds, progress=False)  # the baseline's detections + AB3DMOT
    else:
        run = track_dataset(model, ds, progress=False)
    gt = ground_truth_from_spd(data, cfg.val_split)
    det = evaluate_detection(gt, results_from_predictions(run.detection, "detection"))
    trk = evaluate_tracking(gt, results_from_predictions(run.tracking, "tracking"))
    set_train_mode(model, cfg)
    summary = summary_json(det, trk)
    out = {k: summary[k] for k in ("mAP", "AMOTA", "AMOTP", "MOTA", "IDS")} | {"ms_per_frame": run.ms_per_frame}
    car = det.per_class.get("car")
    if car is not None:  # the localisation figures docs/training.md follows
        out |= {"car_AP": car.ap, "car_AP_0.5": car.ap_by_threshold.get(0.5), "car_ATE": summary["per_class"]["car"]["ATE"]}
    return out


def _resumable_config(out: Path) -> TrainConfig:
    """The saved configuration of run folder ``out``, checked to be resumable (its last checkpoint pair exists).

    Raises:
        ConfigError: nothing to resume (no config.json), or the run stopped before its first checkpoint.
        DataFormatError: config.json is unreadable or not a TrainConfig.
    """
    saved = out / "config.json"
    if not saved.is_file():
        raise ConfigError(f"--resume: {saved} not found (nothing to resume in {out})")
    try:
        cfg = from_dict(TrainConfig, json.loads(saved.read_text(encoding="utf-8")))
    except (ValueError, TypeError, KeyError, AttributeError, RecursionError) as exc:  # JSONDecodeError, ConfigError
        raise DataFormatError(saved, f"not a training configuration ({_first_line(exc)})") from None
    missing = [name for name in ("last.safetensors", "last.state.pt") if not (out / name).is_file()]
    if missing:
        raise ConfigError(f"--resume: {out} has no {' / '.join(missing)}: the run stopped before its first checkpoint "
                          f"(written every {cfg.checkpoint_every} steps); start it again without --resume")
    return cfg


def train(data: str | Path, out: str | Path, cfg: TrainConfig, resume: bool = False, progress: bool = True,
          stop_after: int | None = None) -> TrainResult:
    """Train on ``data`` (an SPD root) into run folder ``out``.

    Args:
        resume: continue from ``out/last.*`` (same optimiser, schedule, RNG and data position).
        stop_after: stop (with a checkpoint) after this many steps of this call - for tests and
            time-boxed sessions; the run can be resumed later.
    """
    data, out = Path(data), Path(out)
    info: DistInfo = init_distributed(cfg.device, flag="device")  # a TrainConfig key (--set device=...)
    if resume:
        cfg = _resumable_config(out)
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    frozen = cfg.freeze_backbone or cfg.freeze_encoder or cfg.freeze_features
    if frozen and cfg.architecture is not Architecture.LETVIC:
        raise ConfigError("freeze_backbone / freeze_encoder / freeze_features apply to LET-VIC / LET-V training only")
    if cfg.train_only_message and not (cfg.architecture is Architecture.LETVIC and cfg.model.message.enabled
                                       and cfg.model.use_infrastructure):
        raise ConfigError("train_only_message needs a codec: set model.message.* (e.g. "
                          "model.message.bottleneck_channels=8) on a LET-VIC model")
    model, forward, description = _build(cfg, info.device)
    earlier: dict = {}
    if cfg.init_from and not resume:
        tensors, init_metadata = load_weights(cfg.init_from)
        own = model.state_dict()
        # modules a model trained without them starts from their own initialisation: the codec, the fine map's
        # infrastructure term and the side gates (zero-initialised) and the side scale (0.5: the mean) - the same
        # outputs until they learn
        fresh = [p for p in FRESH_KEYS
                 if any(re.search(p, k) for k in own) and not any(re.search(p, k) for k in tensors)]
        tensors |= {k: v for k, v in own.items() if any(re.search(p, k) for p in fresh)}
        new_codec = FRESH_KEYS[0] in fresh
        try:
            check_state_dict(cfg.init_from, tensors, model)  # names a missing / mis-shaped tensor
        except DataFormatError as exc:
            raise ConfigError(f"init_from {cfg.init_from}: weights do not fit this model configuration "
                              f"(tensor {exc.field}: {exc.message})") from None
        model.load_state_dict(tensors)
        earlier = earlier_stages(init_metadata)
        if new_codec:
            from letvic.engine.codec_init import init_codec_pca

            kept = init_codec_pca(model, data, cfg.train_split, cfg.message_init_frames, cfg.seed)
            if info.is_main and kept:
                print("codec bottleneck from principal components: variance kept per level "
                      + ", ".join(f"{v:.3f}" for v in kept))
    if cfg.init_backbone_from and cfg.init_from:
        raise ConfigError("init_from and init_backbone_from exclude each other: init_from already sets every "
                          "weight, the pillar nets and trunk included")
    if cfg.init_backbone_from and not resume:
        kept = load_backbone(model, cfg.init_backbone_from)
        if info.is_main and kept:
            print(f"init_backbone_from {cfg.init_backbone_from}: kept the initialisation of {', '.join(kept)}")
    set_train_mode(model, cfg)  # before DDP and the optimiser see which parameters train
    wrapped: nn.Module = forward
    if info.distributed:
        wrapped = nn.parallel.DistributedDataParallel(
            forward, device_ids=None, find_unused_parameters=True)  # inputs are numpy clips: nothing to move

    dataset = ClipDataset(data, cfg.train_split, cfg.clips, seed=cfg.seed)
    if len(dataset) == 0:
        raise ConfigError(f"{data}: split {cfg.train_split!r} has no clip of {cfg.clips.length} frames")
    sampler = torch.utils.data.DistributedSampler(dataset, num_replicas=info.world_size, rank=info.rank,
                                                  shuffle=True, seed=cfg.seed, drop_last=True)
    per_epoch = len(sampler)
    total = cfg.max_iters if cfg.max_iters > 0 else cfg.epochs * per_epoch
    optimizer = build_optimizer(model.named_parameters(), cfg.optim)
    scheduler = build_scheduler(optimizer, lambda: total, cfg.optim)

    step, epoch, pos, losses, seconds_before = 0, 0, 0, [], 0.0
    if resume:
        tensors, last_metadata = load_weights(out / "last.safetensors")
        last_training = last_metadata.get("training") or {}
        if "before" in last_training:  # recorded when the run started (init_from may have changed since)
            earlier = last_training["before"] or {}
        elif cfg.init_from and Path(cfg.init_from).is_file():  # a run started before the trainer recorded it
            earlier = earlier_stages(load_metadata(cfg.init_from))
        check_state_dict(out / "last.safetensors", tensors, model)
        st = load_training_state(out / "last.state.pt")
        state_step = st.get("step") if isinstance(st, dict) else None
        if state_step is None or state_step != last_metadata.get("step"):
            raise DataFormatError(out / "last.state.pt", f"training state at step {state_step} does not match "
                                  f"last.safetensors at step {last_metadata.get('step')} (the pair was not written "
                                  "together); start again, or from last.safetensors with --set init_from=...",
                                  field="step")
        model.load_state_dict(tensors)
        fused = [g.get("fused") for g in optimizer.param_groups]
        optimizer.load_state_dict(st["optimizer"])
        keep_fused(optimizer, fused)
        scheduler.load_state_dict(st["scheduler"])
        _set_rng_state(st["rng"])
        step, epoch, pos, losses = st["step"], st["epoch"], st["position"], list(st["losses"])
        total, seconds_before = st["total"], float(st.get("seconds", 0.0))
    log = RunLog(out, enabled=info.is_main)
    if info.is_main:
        (out / "config.json").write_text(json.dumps(to_dict(cfg), indent=2))

    hardware = hardware_name(info.device, info.world_size)

    def checkpoint(name: str) -> Path:
        path = out / f"{name}.safetensors"
        if info.is_main:
            seconds = seconds_before + time.perf_counter() - start_time  # training wall time over all calls
            provenance = {"hardware": hardware, "horizon": total, "time_budget_s": cfg.time_budget_s,
                          "max_iters": cfg.max_iters, "seconds": round(seconds, 1),
                          "init_from": init_from_name(cfg.init_from) if cfg.init_from else "",
                          "before": earlier}
            metadata = description | {"preset": cfg.preset, "step": step, "training": provenance}
            if name == "last":  # weights and training state renamed into place together
                save_checkpoint_pair(path, model.state_dict(), metadata, out / "last.state.pt", {
                    "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(), "rng": _rng_state(),
                    "step": step, "epoch": epoch, "position": pos, "losses": losses, "total": total,
                    "seconds": seconds})
            else:
                save_weights(path, model.state_dict(), metadata)
        return path

    start_time, done_this_call, val_metrics = time.perf_counter(), 0, None
    bar = tqdm(total=total, initial=step, desc="train", unit="clip", disable=not (progress and info.is_main),
               dynamic_ncols=True)
    set_train_mode(model, cfg)
    stopped, saved_step = False, -1
    while step < total and not stopped:
        sampler.set_epoch(epoch)
        dataset.set_epoch(epoch)
        order = list(sampler)[pos:]
        # a private generator keeps worker seeding off the global RNG, so a resumed run draws the same
        # dropout / query-interaction randomness as an uninterrupted one
        # bad input in a worker comes back as a LoadFailure and is re-raised here as itself
        loader = torch.utils.data.DataLoader(ReportingClips(dataset), batch_size=1, sampler=order,
                                             collate_fn=first_item,
                                             num_workers=cfg.num_workers,
                                             generator=torch.Generator().manual_seed(cfg.seed + epoch))
        for item in loader:
            clip = raise_failure(item)
            loss, stats = wrapped(clip)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = (nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
                         if cfg.optim.grad_clip > 0 else torch.tensor(0.0))
            optimizer.step()
            scheduler.step()
            step, pos, done_this_call = step + 1, pos + 1, done_this_call + 1
            if cfg.time_budget_s > 0 and done_this_call == cfg.budget_probe_steps and not resume:
                seconds_per_step = (time.perf_counter() - start_time) / done_this_call
                fitted = broadcast_int(int(cfg.time_budget_s / seconds_per_step))  # one horizon for all ranks
                if fitted < total:
                    total = max(step + 1, fitted)
                    bar.total = total
                    log.log(step, "budget", {"total_steps": total, "seconds_per_step": seconds_per_step})
            value = float(all_reduce_mean(loss.detach()))
            losses.append(value)
            bar.update(1)
            rate = done_this_call / max(1e-9, time.perf_counter() - start_time)
            bar.set_postfix(loss=f"{value:.3f}", clips_s=f"{rate * info.world_size:.2f}")
            if step % cfg.log_every == 0 or step == total:
                log.log(step, "train", {"loss": value, "lr": optimizer.param_groups[0]["lr"],
                                        "grad_norm": float(grad_norm), "clips_per_s": rate * info.world_size,
                                        **stats})
            if cfg.val_every and cfg.val_split and step % cfg.val_every == 0 and step < total and info.is_main:
                val_metrics = _validate(model, data, cfg)
                kept = {"weights": checkpoint(f"step{step}").name} if cfg.keep_val_weights else {}
                if val_metrics is not None:
                    log.log(step, "val", {k: v for k, v in val_metrics.items() if v is not None}, **kept)
            if step % cfg.checkpoint_every == 0:
                checkpoint("last")
                saved_step = step
            stopped = stop_after is not None and done_this_call >= stop_after
            if step >= total or stopped:
                break
        else:
            epoch, pos = epoch + 1, 0
    bar.close()
    if saved_step != step:
        checkpoint("last")
    final = out / "final.safetensors"
    if step >= total:
        final = checkpoint("final")
        if cfg.val_split and info.is_main:
            val_metrics = _validate(model, data, cfg)
            if val_metrics is not None:
                log.log(step, "val", {k: v for k, v in val_metrics.items() if v is not None})
    log.close()
    return TrainResult(model, out, step, time.perf_counter() - start_time, losses, final, val_metrics)
