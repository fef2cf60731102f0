import pytest
import torch

from letvic.engine.distributed import all_reduce_mean, init_distributed, pick_device


def test_single_process_defaults(monkeypatch):
    for k in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    info = init_distributed("cpu")
    assert info.world_size == 1 and info.is_main and not info.distributed
    x = torch.tensor([2.0])
    assert all_reduce_mean(x) is x


def test_pick_device():
    assert pick_device("cpu").type == "cpu"
    assert pick_device(None).type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA"):
            pick_device("cuda")
