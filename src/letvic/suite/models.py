"""The models of the suite, as a plain list (no registry): which checkpoint, which table, how to train.

Checkpoints are ``<assets>/<name>.safetensors`` with ``name`` = ``<model>_<preset>[_<variant>]``:

- latency suite (Table I): ``letvic_small``, ``letv_small``, ``pointpillars_small_{vehicle,early,
  intermediate,late}`` (PointPillars + AB3DMOT per fusion mode), and the diagnostic row
  ``letvic_small_ab3dmot`` ("LET-VIC detections + AB3DMOT": ``letvic_small``'s checkpoint, its own
  detections tracked by AB3DMOT - no checkpoint of its own, ``ModelEntry.weights_of``), ``ffnet_small``
  and ``v2vnet_small`` (FFNet + AB3DMOT, V2VNet + AB3DMOT: the paper's other two baselines);
- CEC suite (Table III): ``letvic_small_cec_{none,global,per_query,predicted}`` (``model.encoder.cec``);
- sparse suite (Table II): ``letvic_small_sparse``, ``letv_small_sparse``, trained on the ``sparse``
  preset's train split (the paper trains separately on V2X-Sim). The paper's Table II has
  LET-V and LET-VIC only, so the tracking-by-detection baselines have no sparse rows.
"""

from __future__ import annotations

from pathlib import Path

from letvic.errors import ConfigError
from letvic.suite.config import ASSETS, DataKind, ModelEntry, ModelKind, Suite

CEC_MODES: tuple[str, ...] = ("none", "global", "per_query", "predicted")
FUSION_MODES: tuple[str, ...] = ("vehicle", "early", "intermediate", "late")
_LETV = ("model.use_infrastructure=false",)
#: display name of the diagnostic row: LET-VIC's own detections tracked by AB3DMOT (Table I)
LETVIC_AB3DMOT_DISPLAY = "LET-VIC detections + AB3DMOT"


def model_entries(preset: str = "small", assets: Path = ASSETS) -> list[ModelEntry]:
    """Every model of the suite in table order (see the module docstring for names)."""
    a = Path(assets)

    def ckpt(name: str) -> Path:
        return a / f"{name}.safetensors"

    entries = [
        ModelEntry(f"letvic_{preset}", "LET-VIC", ModelKind.LETVIC, Suite.LATENCY, ckpt(f"letvic_{preset}"), preset),
        ModelEntry(f"letv_{preset}", "LET-V", ModelKind.LETVIC, Suite.LATENCY, ckpt(f"letv_{preset}"), preset, _LETV),
    ]
    for mode in FUSION_MODES:
        name = f"pointpillars_{preset}_{mode}"
        entries.append(ModelEntry(name, f"PointPillars ({mode}) + AB3DMOT", ModelKind.POINTPILLARS, Suite.LATENCY,
                                  ckpt(name), preset, fusion=mode))
    entries.append(ModelEntry(f"letvic_{preset}_ab3dmot", LETVIC_AB3DMOT_DISPLAY, ModelKind.LETVIC_AB3DMOT,
                              Suite.LATENCY, ckpt(f"letvic_{preset}"), preset, weights_of=f"letvic_{preset}"))
    entries += [ModelEntry(f"ffnet_{preset}", "FFNet + AB3DMOT", ModelKind.FFNET, Suite.LATENCY,
                           ckpt(f"ffnet_{preset}"), preset),
                ModelEntry(f"v2vnet_{preset}", "V2VNet + AB3DMOT", ModelKind.V2VNET, Suite.LATENCY,
                           ckpt(f"v2vnet_{preset}"), preset)]
    for mode in CEC_MODES:
        name = f"letvic_{preset}_cec_{mode}"
        entries.append(ModelEntry(name, f"LET-VIC (CEC {mode})", ModelKind.LETVIC, Suite.CEC, ckpt(name), preset,
                                  (f"model.encoder.cec={mode}",)))
    entries += [
        ModelEntry(f"letv_{preset}_sparse", "LET-V", ModelKind.LETVIC, Suite.SPARSE, ckpt(f"letv_{preset}_sparse"),
                   preset, _LETV, DataKind.SPARSE),
        ModelEntry(f"letvic_{preset}_sparse", "LET-VIC", ModelKind.LETVIC, Suite.SPARSE,
                   ckpt(f"letvic_{preset}_sparse"), preset, (), DataKind.SPARSE),
    ]
    return entries


def select_entries(entries: list[ModelEntry], suites: tuple[Suite, ...], names: tuple[str, ...] = ()) -> list[ModelEntry]:
    """The entries of ``suites``, restricted to ``names`` (model names or display names) when given.

    Raises:
        ConfigError: a name that matches no entry (the message lists the valid names).
    """
    chosen = [e for e in entries if e.suite in suites]
    if not names:
        return chosen
    wanted = {n.strip() for n in names if n.strip()}
    known = {e.name for e in entries} | {e.display for e in entries}
    unknown = sorted(wanted - known)
    if unknown:
        raise ConfigError(f"--models: unknown {unknown}; expected some of {sorted(e.name for e in entries)}")
    return [e for e in chosen if e.name in wanted or e.display in wanted]
