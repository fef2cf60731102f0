from letvic.engine.run_log import RunLog, read_log


def test_jsonl_and_tensorboard(tmp_path):
    with RunLog(tmp_path / "run") as log:
        log.log(1, "train", {"loss": 2.5})
        log.log(2, "val", {"AMOTA": 0.3}, split="val")
    with open(tmp_path / "run" / "log.jsonl", "a") as f:
        f.write('{"step": 3, "kind": "tr')  # a killed run's half line
    recs = read_log(tmp_path / "run" / "log.jsonl")
    assert [r["step"] for r in recs] == [1, 2] and recs[1]["AMOTA"] == 0.3 and recs[1]["split"] == "val"
    assert list((tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*"))


def test_disabled_writes_nothing(tmp_path):
    log = RunLog(tmp_path / "r", enabled=False)
    log.log(1, "train", {"loss": 1.0})
    log.close()
    assert not (tmp_path / "r").exists()
