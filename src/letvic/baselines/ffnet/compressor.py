"""The learned compressor of an infrastructure BEV map (the release's ``ReduceInfTC``): encoder to a
small latent (what is sent), decoder back to the map's shape (on the vehicle).

Encoder: Conv3x3 (C -> hidden) + BN + ReLU, then ``downsample`` x [Conv3x3 stride 2 + BN + ReLU]
(the last one to ``latent_channels``). Decoder: ``downsample`` x [ConvTranspose 4x4 stride 2 + BN +
ReLU] (the first from ``latent_channels``), then Conv3x3 (hidden -> C) + BN + ReLU - or, for a
signed output (the feature flow), a plain Conv3x3 initialised to zero (an untrained flow is 0). A
map of (B, C, H, W) becomes a latent (B, latent, H / 2**d, W / 2**d) and back (B, C, H, W).
"""

from __future__ import annotations

from torch import Tensor, nn

from letvic.baselines.ffnet.config import CompressorConfig


def _block(conv: nn.Module, channels: int) -> nn.Sequential:
    return nn.Sequential(conv, nn.BatchNorm2d(channels), nn.ReLU(inplace=True))


class MapCompressor(nn.Module):
    """``encode(map (B, C, H, W)) -> latent``, ``decode(latent) -> (B, C, H, W)``.

    Args:
        channels: C, the map's channels.
        cfg: latent channels, hidden channels, stride-2 stages.
        signed: the decoder ends in a plain, zero-initialised convolution (no BN / ReLU).
    """

    def __init__(self, channels: int, cfg: CompressorConfig, signed: bool = False) -> None:
        super().__init__()
        hid, lat, d = cfg.hidden_channels, cfg.latent_channels, cfg.downsample
        enc = [_block(nn.Conv2d(channels, hid, 3, padding=1, bias=False), hid)]
        for i in range(d):
            out = lat if i == d - 1 else hid
            enc.append(_block(nn.Conv2d(hid, out, 3, stride=2, padding=1, bias=False), out))
        dec = []
        for i in range(d):
            src = lat if i == 0 else hid
            dec.append(_block(nn.ConvTranspose2d(src, hid, 4, stride=2, padding=1, bias=False), hid))
        if signed:
            last = nn.Conv2d(hid, channels, 3, padding=1)
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
            dec.append(last)
        else:
            dec.append(_block(nn.Conv2d(hid, channels, 3, padding=1, bias=False), channels))
        self.encoder = nn.Sequential(*enc)
        self.decoder = nn.Sequential(*dec)

    def encode(self, features: Tensor) -> Tensor:
        """(B, C, H, W) -> (B, latent_channels, H / 2**d, W / 2**d)."""
        return self.encoder(features)

    def decode(self, latent: Tensor) -> Tensor:
        """(B, latent_channels, h, w) -> (B, C, h * 2**d, w * 2**d)."""
        return self.decoder(latent)
