import pickle

import pytest
import torch

from letvic.engine.checkpoint import load_training_state, load_weights, save_training_state, save_weights
from letvic.errors import DataFormatError


def test_weights_round_trip(tmp_path):
    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    path = tmp_path / "m.safetensors"
    save_weights(path, model.state_dict(), {"preset": "tiny", "step": 7})
    tensors, meta = load_weights(path)
    assert meta == {"preset": "tiny", "step": 7}
    other = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    other.load_state_dict(tensors)
    x = torch.randn(5, 3)
    model.eval(), other.eval()
    torch.testing.assert_close(model(x), other(x))
    assert not list(tmp_path.glob("*.tmp"))


def test_bad_weights_named(tmp_path):
    with pytest.raises(DataFormatError, match="not found"):
        load_weights(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00" * 20)
    with pytest.raises(DataFormatError, match="bad.safetensors"):
        load_weights(bad)


def test_training_state_refuses_code(tmp_path):
    good = tmp_path / "s.pt"
    save_training_state(good, {"step": 3, "rng": torch.get_rng_state()})
    assert load_training_state(good)["step"] == 3

    class Evil:
        def __reduce__(self):
            return (print, ("executed",))

    evil = tmp_path / "evil.pt"
    with open(evil, "wb") as f:
        pickle.dump({"x": Evil()}, f, protocol=2)
    with pytest.raises(DataFormatError, match="evil.pt"):
        load_training_state(evil)


def test_written_files_have_ordinary_permissions(tmp_path):
    import os
    import stat

    path = tmp_path / "p.safetensors"
    save_weights(path, {"w": torch.zeros(2)}, {})
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_trained_totals_add_the_earlier_stages_and_say_none_where_unknown():
    from letvic.engine.checkpoint import trained_totals

    assert trained_totals({"step": 5, "training": {"seconds": 2.5, "before": {"steps": 10, "seconds": 7.0}}}) == (15, 9.5)
    assert trained_totals({"step": 5, "training": {"seconds": 2.5, "before": {}}}) == (5, 2.5)
    assert trained_totals({"step": 5}) == (5, None)  # written before the trainer recorded its time
    assert trained_totals({}) == (None, None)


def _stage(path, step, seconds, **training):
    save_weights(path, {"w": torch.arange(3.0)}, {"preset": "tiny", "step": step,
                                                   "training": {"seconds": seconds, "init_from": ""} | training})


def test_record_earlier_stages_adds_the_first_stage_and_keeps_the_tensors(tmp_path):
    from letvic.engine.checkpoint import record_earlier_stages, trained_totals

    _stage(tmp_path / "a" / "final.safetensors", 10, 60.0)
    _stage(tmp_path / "b" / "final.safetensors", 5, 30.0)
    out = tmp_path / "shipped.safetensors"
    meta = record_earlier_stages(tmp_path / "b" / "final.safetensors", tmp_path / "a" / "final.safetensors", out)
    tensors, written = load_weights(out)
    assert written == meta and torch.equal(tensors["w"], torch.arange(3.0))
    assert meta["training"]["before"] == {"steps": 10, "seconds": 60.0}
    assert meta["training"]["init_from"] == "a/final.safetensors"
    assert trained_totals(meta) == (15, 90.0)
    assert "before" not in load_weights(tmp_path / "b" / "final.safetensors")[1]["training"]  # source untouched
    # idempotent; a different record is refused rather than counted twice
    record_earlier_stages(out, tmp_path / "a" / "final.safetensors")
    assert trained_totals(load_weights(out)[1]) == (15, 90.0)
    _stage(tmp_path / "c.safetensors", 3, 1.0)
    with pytest.raises(DataFormatError, match="already records earlier stages"):
        record_earlier_stages(out, tmp_path / "c.safetensors")


def test_record_earlier_stages_errors_name_the_file(tmp_path):
    from letvic.engine.checkpoint import record_earlier_stages

    _stage(tmp_path / "b.safetensors", 5, 30.0)
    save_weights(tmp_path / "old.safetensors", {"w": torch.zeros(1)}, {"preset": "tiny", "step": 7})
    with pytest.raises(DataFormatError, match="old.safetensors.*steps and seconds"):
        record_earlier_stages(tmp_path / "b.safetensors", tmp_path / "old.safetensors")
    with pytest.raises(DataFormatError, match="old.safetensors.*no training record"):
        record_earlier_stages(tmp_path / "old.safetensors", tmp_path / "b.safetensors")
    with pytest.raises(DataFormatError, match="missing.safetensors.*not found"):
        record_earlier_stages(tmp_path / "b.safetensors", tmp_path / "missing.safetensors")


def test_load_metadata_reads_no_tensors_and_names_bad_files(tmp_path):
    from letvic.engine.checkpoint import load_metadata

    _stage(tmp_path / "m.safetensors", 4, 2.0)
    assert load_metadata(tmp_path / "m.safetensors") == load_weights(tmp_path / "m.safetensors")[1]
    with pytest.raises(DataFormatError, match="missing.safetensors.*not found"):
        load_metadata(tmp_path / "missing.safetensors")
    (tmp_path / "bad.safetensors").write_bytes(b"\x00" * 20)
    with pytest.raises(DataFormatError, match="bad.safetensors.*not a readable"):
        load_metadata(tmp_path / "bad.safetensors")
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(1)}, str(tmp_path / "plain.safetensors"))
    with pytest.raises(DataFormatError, match="plain.safetensors.*metadata.letvic"):
        load_metadata(tmp_path / "plain.safetensors")
