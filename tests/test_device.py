"""The device choice of the stages that can use CUDA, here on the CPU."""

import torch

from wildsmoke.core import device
from wildsmoke.io.provenance import make_provenance


def test_cuda_is_chosen_when_torch_sees_a_gpu_and_the_cpu_otherwise(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert device.compute_device() == torch.device("cpu") and device.device_name(torch.device("cpu")) == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert device.compute_device().type == "cuda"
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda _: "Stand-in GPU")
    assert device.device_name(torch.device("cuda")) == "cuda (Stand-in GPU)"


def test_a_driver_that_cannot_name_its_gpu_still_gives_a_name(monkeypatch):
    def fails(_):
        raise RuntimeError("no driver")

    monkeypatch.setattr(torch.cuda, "get_device_name", fails)
    assert device.device_name(torch.device("cuda")) == "cuda (a GPU torch cannot name)"


def test_provenance_records_the_device_only_where_a_stage_names_one(tmp_path):
    (tmp_path / "in.txt").write_text("x")
    assert "device" not in make_provenance("ingest", {}, {"a": tmp_path / "in.txt"})
    assert make_provenance("dehaze", {}, {"a": tmp_path / "in.txt"}, "cpu")["device"] == "cpu"
