"""The device setting: its spelling, and the learners on every device this machine has (the CPU here; each CUDA
device where present): parameters, buffers and outputs where the setting puts them, policy bundles on the CPU, and
checkpoints that load across devices."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.bc_agent import BCLearner, BCPolicy
from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import load_section
from robohorizon_nodes.device_spec import check_device_spec
from robohorizon_nodes.torch_device import resolve_device, to_device
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

DEVICES = ["cpu"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())]


def tensors_of(*modules):
    for module in modules:
        yield from module.named_parameters()
        yield from module.named_buffers()


@pytest.mark.parametrize("spec", ["auto", "cpu", "cuda", "cuda:0", "cuda:12"])
def test_the_four_spellings_are_accepted(spec):
    assert check_device_spec(spec) == spec


@pytest.mark.parametrize("spec", ["gpu", "CUDA", "cuda:", "cuda:x", "cpu:0", "", "mps", None])
def test_other_spellings_are_refused_with_the_choices(spec):
    with pytest.raises(ValueError, match="auto .*cpu, cuda or cuda:<index>"):
        check_device_spec(spec)


def test_auto_is_cuda_exactly_when_torch_sees_it():
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the refusal is for machines without")
def test_cuda_on_a_machine_without_it_is_refused_naming_the_way_out():
    with pytest.raises(ValueError, match="no CUDA device.*device=cpu or auto"):
        resolve_device("cuda")


def test_a_cuda_index_past_the_machines_devices_is_refused():
    with pytest.raises(ValueError, match="CUDA"):
        resolve_device(f"cuda:{torch.cuda.device_count() + 3}")


def test_train_section_checks_the_device():
    assert load_section("train", preset="tiny", overrides={"device": "cpu"}).device == "cpu"
    with pytest.raises(ValueError, match="device must be"):
        load_section("train", preset="tiny", overrides={"device": "gpu0"})


def test_to_device_keeps_values_and_dtype():
    x = np.arange(6, dtype=np.float64).reshape(2, 3)
    for spec in DEVICES:
        t = to_device(x, torch.device(spec), np.float32)
        assert t.dtype == torch.float32 and t.device == torch.device(spec)
        np.testing.assert_array_equal(t.cpu().numpy(), x.astype(np.float32))


@pytest.mark.parametrize("spec", DEVICES)
def test_the_learner_updates_on_its_device_and_exports_a_cpu_policy(spec, tmp_path):
    device = torch.device(spec)
    cfg = tiny_config()
    learner = Learner(cfg, FEAT_SHAPE, seed=0, device=spec)
    metrics = learner.update(make_batch())
    assert learner.updates == 1 and all(np.isfinite(v) for v in metrics.values()), metrics
    misplaced = [name for name, t in tensors_of(learner.world_model, learner.behavior) if t.device != device]
    assert misplaced == [], misplaced
    for opt in (learner.wm_opt, learner.actor_opt, learner.critic_opt):
        for state in opt.state.values():
            assert all(v.device == device for v in state.values() if torch.is_tensor(v) and v.dim() > 0)
    policy = Policy(cfg, FEAT_SHAPE, max_delta_m=0.02, seed=1)
    policy.load_weights(learner.export_policy())   # the actors' path: bytes -> a CPU policy
    action = policy.act(np.zeros(FEAT_SHAPE, np.float32), explore=False)
    assert action.shape == (4,) and np.all(np.isfinite(action))

    learner.save(tmp_path / "learner.pt")
    for other in DEVICES:                          # a checkpoint from one device loads on every other
        again = Learner.load(tmp_path / "learner.pt", device=other)
        assert again.updates == 1
        assert all(t.device == torch.device(other) for _, t in tensors_of(again.world_model, again.behavior))
        again.update(make_batch(seed=1))
        assert again.updates == 2


def test_a_cpu_saved_learner_resumes_with_the_same_next_update_on_the_cpu(tmp_path):
    cfg = tiny_config()
    learner = Learner(cfg, FEAT_SHAPE, seed=0, device="cpu")
    learner.update(make_batch())
    learner.save(tmp_path / "learner.pt")
    expected = learner.update(make_batch(seed=1))
    resumed = Learner.load(tmp_path / "learner.pt", device="cpu").update(make_batch(seed=1))
    assert resumed == pytest.approx(expected, rel=1e-6, abs=1e-7)


@pytest.mark.parametrize("spec", DEVICES)
def test_the_bc_learner_updates_on_its_device_and_exports_a_cpu_policy(spec, tmp_path):
    device = torch.device(spec)
    cfg = dataclasses.replace(load_section("bc", preset="tiny"), prev_action_dropout=0.5)
    learner = BCLearner(cfg, FEAT_SHAPE, seed=0, device=spec)
    metrics = learner.update(make_batch())
    assert learner.updates == 1 and np.isfinite(metrics["bc_loss"])
    assert all(t.device == device for _, t in tensors_of(learner.actor))
    policy = BCPolicy(cfg, FEAT_SHAPE, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    assert np.all(np.isfinite(policy.act(np.zeros(FEAT_SHAPE, np.float32), explore=False)))
    learner.save(tmp_path / "bc.pt")
    for other in DEVICES:
        again = BCLearner.load(tmp_path / "bc.pt", device=other)
        assert all(t.device == torch.device(other) for _, t in tensors_of(again.actor))
        again.update(make_batch(seed=1))



@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the refusal is for machines without")
def test_train_refuses_a_missing_cuda_before_making_anything(tmp_path, capsys):
    from robohorizon_nodes.cli.main import main

    out = tmp_path / "run"
    assert main(["train", "--task", "phone_on_base", "--in-process", "--preset", "tiny", "--device", "cuda",
                 "--out", str(out)]) == 2
    assert "no CUDA device" in capsys.readouterr().err and not out.exists()


def test_train_refuses_a_misspelt_device(tmp_path, capsys):
    from robohorizon_nodes.cli.main import main

    assert main(["train", "--task", "phone_on_base", "--in-process", "--preset", "tiny", "--device", "gpu",
                 "--out", str(tmp_path / "run")]) == 2
    assert "device must be" in capsys.readouterr().err


@pytest.mark.parametrize("spec", DEVICES)
def test_the_online_mae_trains_on_the_learners_device_and_exports_a_cpu_encoder(spec, tmp_path):
    from tests.test_online_mae import frames_batch, online_config, tiny_mae

    device = torch.device(spec)
    cfg = online_config()
    learner = Learner(cfg, FEAT_SHAPE, seed=0, mae=tiny_mae(), device=spec)
    metrics = learner.update(frames_batch())
    assert metrics["mae_updates"] == 1 and np.isfinite(metrics["mae_loss"])
    model = learner.online_mae.model
    assert [n for n, t in tensors_of(model, learner.world_model) if t.device != device] == []
    for state in learner.online_mae.optimiser.state.values():
        assert all(v.device == device for v in state.values() if torch.is_tensor(v) and v.dim() > 0)
    bundle = learner.export_policy()
    policy = Policy(cfg, FEAT_SHAPE, max_delta_m=0.02, seed=1, mae_cfg=model.cfg)
    policy.load_weights(bundle)                    # the actors' CPU policy encodes with the exported encoder
    front = np.full((1, 32, 32, 3), 120, np.uint8)
    feat = policy.front_encoder(front)[0]
    with torch.no_grad():
        on_device = model.encode_front(torch.from_numpy(front)).cpu().numpy()[0]
    np.testing.assert_allclose(feat, on_device, rtol=1e-4, atol=1e-5)   # the exported weights are the trained ones
    assert np.all(np.isfinite(policy.act(feat, explore=False)))
    learner.save(tmp_path / "learner.pt")
    for other in DEVICES:
        again = Learner.load(tmp_path / "learner.pt", device=other)
        assert all(t.device == torch.device(other) for _, t in tensors_of(again.online_mae.model))
        assert again.update(frames_batch(seed=1))["mae_updates"] == 2


def test_sense_section_checks_the_device():
    assert load_section("sense", preset="cpu", overrides={"device": "cpu"}).device == "cpu"
    with pytest.raises(ValueError, match="device must be"):
        load_section("sense", preset="cpu", overrides={"device": "cuda0"})


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the refusal is for machines without")
def test_pretrain_refuses_a_missing_cuda_before_reading_the_demos(tmp_path, capsys):
    from robohorizon_nodes.cli.main import main

    empty = tmp_path / "demos"
    (empty / "meta").mkdir(parents=True)
    (empty / "meta" / "info.json").write_text("{}")   # looks like a store; reading it would fail differently
    out = tmp_path / "mae"
    assert main(["pretrain", "--task", "phone_on_base", "--demos", str(empty), "--device", "cuda",
                 "--out", str(out)]) == 2
    assert "no CUDA device" in capsys.readouterr().err and not (out / "checkpoint.pt").exists()


def test_pretrain_refuses_a_misspelt_device(tmp_path, capsys):
    from robohorizon_nodes.cli.main import main

    assert main(["pretrain", "--task", "phone_on_base", "--demos", str(tmp_path), "--device", "gpu",
                 "--out", str(tmp_path / "mae")]) == 2
    assert "device must be" in capsys.readouterr().err
