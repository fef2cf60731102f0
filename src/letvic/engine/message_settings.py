"""A trained model's message codec at inference: a named preset or ``message.*`` overrides applied to a loaded
checkpoint (``letvic track --message`` / ``--set message.KEY=VALUE``), and the size of the message it would
send for an infrastructure sweep (``len()`` of the serialised, signed message, :mod:`letvic.runtime.message`).

Inference settings (quantisation, sparsity threshold, zstandard level, and the sent levels of a codec without
a bottleneck) may change on any checkpoint; a learned bottleneck only comes from training
(``letvic train --set model.message.bottleneck_channels=K``): a setting that needs other codec weights than the
checkpoint's is a ConfigError; ``none`` runs any checkpoint without its codec.
"""

from __future__ import annotations

from dataclasses import replace

from letvic.data.structures import AgentFrame
from letvic.errors import ConfigError
from letvic.models.codec import MessageCodec
from letvic.models.codec_config import message_preset
from letvic.models.letvic import LETVIC
from letvic.overrides import apply_overrides

#: the key prefixes of message overrides (``--set message.quantisation=int8`` or ``model.message...``)
PREFIXES = ("message.", "model.message.")


def is_message_key(item: str) -> bool:
    return item.strip().startswith(PREFIXES)


def with_message(model: LETVIC, preset: str | None, overrides: list[str]) -> LETVIC:
    """``model`` with its codec set to ``preset`` (a name of ``MESSAGE_PRESETS``; None: the checkpoint's)
    and then ``overrides`` (``message.KEY=VALUE``). Raises ConfigError for an unknown preset or key, a value
    out of range, a LET-V model, or a setting that needs codec weights the checkpoint lacks."""
    if preset is None and not overrides:
        return model
    old = model.cfg.message
    new = message_preset(preset) if preset is not None else old
    try:
        new = apply_overrides(new, [item.strip().split("message.", 1)[1] for item in overrides])
    except ConfigError as exc:
        raise ConfigError(f"message settings: {exc}") from None
    if new.enabled and not model.cfg.use_infrastructure:
        raise ConfigError("a LET-V model (use_infrastructure false) sends no message: it has no codec to set")
    trained = old.bottleneck_channels > 0
    if new.enabled and (trained or new.bottleneck_channels) and not new.same_weights(old):
        raise ConfigError(
            f"message settings: levels {list(new.levels)} / bottleneck_channels {new.bottleneck_channels} need codec "
            f"weights this checkpoint does not have (it has levels {list(old.levels)} / bottleneck_channels "
            f"{old.bottleneck_channels}); train them: letvic train --set model.message.bottleneck_channels=K "
            "--set train_only_message=true --set init_from=CHECKPOINT (docs/training.md)")
    cfg = replace(model.cfg, message=new)  # checks the ranges against the trunk (ConfigError)
    codec = None
    if new.enabled:
        codec = MessageCodec(new, cfg.trunk.fpn_channels, cfg.trunk.num_levels).to(model.device)
        if model.message is not None:
            codec.load_state_dict(model.message.state_dict())
        codec.train(model.training)
    model.cfg, model.message = cfg, codec
    return model


class MessageMeter:
    """The bytes of the message a model sends per infrastructure sweep: the sweep through the roadside half,
    coded (version 2) or as float32 maps (version 1, the uncompressed message) and signed with a throwaway key.

    ``sizes``: the byte count of each measured sweep, in order.
    """

    def __init__(self, model: LETVIC) -> None:
        from letvic.runtime.keys import SigningKey
        from letvic.runtime.message import model_id

        self.model = model
        self.key = SigningKey.generate()
        self.model_id = model_id(model)
        self.sizes: list[int] = []

    def measure(self, sweep: AgentFrame) -> int:
        from letvic.runtime.message import FeatureDtype, encode
        from letvic.runtime.split import roadside_features

        features = roadside_features(self.model, sweep)
        data = encode(features, self.key, len(self.sizes) + 1, self.model_id, FeatureDtype.FLOAT32,
                      sent_ns=1, codec=self.model.message)
        self.sizes.append(len(data))
        return len(data)

