import numpy as np
import pytest
import torch

from pushgrasp.learn import checkpoint
from pushgrasp.learn.model import MultiTaskNet, euclidean_loss, grasp_loss


def _imgs(b=4, seed=0):
    return torch.rand(b, 3, 64, 64, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("preset", ["small", "paper"])
def test_head_shapes(preset):
    net = MultiTaskNet(preset).eval()
    x = _imgs(2)
    assert net.grasp(x).shape == (2, 18)
    assert net.push(x, x).shape == (2, 5)
    assert net.poke(x).shape == (2, 2)


def test_paper_preset_keeps_layer_sizes():
    net = MultiTaskNet("paper")
    convs = [m for m in net.tower if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size) for c in convs] == [(96, (11, 11)), (256, (11, 11)), (128, (5, 5))]
    assert net.grasp_head[1].out_features == 512 and net.grasp_head[-1].out_features == 18
    assert net.push_conv[0].out_channels == 128 and net.push_conv[0].kernel_size == (5, 5)


def test_grasp_loss_reaches_only_attempted_angle():
    logits = torch.zeros(3, 18, requires_grad=True)
    grasp_loss(logits, torch.tensor([2, 7, 17]), torch.tensor([1.0, 0.0, 1.0])).backward()
    mask = torch.zeros(3, 18, dtype=torch.bool)
    mask[[0, 1, 2], [2, 7, 17]] = True
    assert (logits.grad[mask] != 0).all()
    assert (logits.grad[~mask] == 0).all()


@pytest.mark.parametrize("task", ["grasp", "push", "poke"])
def test_gradients_reach_shared_and_own_head_only(task):
    net = MultiTaskNet("small")
    x = _imgs()
    out = {"grasp": lambda: grasp_loss(net.grasp(x), torch.zeros(4), torch.ones(4)),
           "push": lambda: euclidean_loss(net.push(x, _imgs(seed=1)), torch.ones(4, 5)),
           "poke": lambda: euclidean_loss(net.poke(x), torch.ones(4, 2))}[task]()
    out.backward()
    heads = {"grasp": ["grasp_head"], "push": ["push_conv", "push_head"], "poke": ["poke_head"]}
    for name, p in net.named_parameters():
        got = p.grad is not None and p.grad.abs().sum() > 0
        prefix = name.split(".")[0]
        if prefix == "tower":
            assert got, name
        elif prefix in heads[task]:
            assert got, name
        else:
            assert not got, name


def test_small_model_overfits_tiny_dataset():
    torch.manual_seed(0)
    net = MultiTaskNet("small", ("grasp",))
    x = _imgs(16, seed=3)
    angle = torch.arange(16) % 18
    success = (torch.arange(16) % 2).float()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(150):
        opt.zero_grad()
        loss = grasp_loss(net.grasp(x), angle, success)
        loss.backward()
        opt.step()
    net.eval()
    picked = net.grasp(x).gather(1, angle.view(-1, 1)).squeeze(1)
    assert ((picked > 0).float() == success).all()


def test_checkpoint_round_trip(tmp_path):
    net = MultiTaskNet("small", ("grasp", "poke")).eval()
    checkpoint.save(tmp_path / "m.safetensors", net, {"poke": {"mean": [0, 0], "std": [1, 1]}})
    back, norm = checkpoint.load(tmp_path / "m.safetensors")
    x = _imgs()
    assert torch.equal(net.grasp(x), back.grasp(x)) and torch.equal(net.poke(x), back.poke(x))
    assert norm["poke"]["std"] == [1, 1]
    with pytest.raises(ValueError, match="'small' model"):
        checkpoint.load(tmp_path / "m.safetensors", expect_preset="paper")


def test_head_norm_round_trip_and_checkpoints_from_before_it(tmp_path):
    """A --head-norm model comes back with its BatchNorm layers; a checkpoint written without
    the head_norm field (before it existed) loads as the paper's heads."""
    from safetensors.torch import load_file, save_file

    net = MultiTaskNet("small", ("grasp", "push", "poke"), head_norm=True).eval()
    checkpoint.save(tmp_path / "n.safetensors", net, {})
    back, _ = checkpoint.load(tmp_path / "n.safetensors")
    assert back.head_norm and sum(isinstance(m, torch.nn.BatchNorm1d) for m in back.modules()) == 5
    x = _imgs()
    assert torch.equal(net.grasp(x), back.grasp(x))
    plain = MultiTaskNet("small", ("grasp",)).eval()
    save_file(plain.state_dict(), str(tmp_path / "old.safetensors"),
              metadata={"preset": "small", "tasks": '["grasp"]', "norm": "{}", "extra": "{}"})
    old, _ = checkpoint.load(tmp_path / "old.safetensors")
    assert not old.head_norm and torch.equal(old.grasp(x), plain.grasp(x))
    assert load_file(str(tmp_path / "old.safetensors")).keys() == old.state_dict().keys()


def test_task_specific_model_has_no_other_heads():
    net = MultiTaskNet("small", ("grasp",))
    assert not hasattr(net, "push_head") and not hasattr(net, "poke_head")
    with pytest.raises(ValueError, match="no push head"):
        net.push(_imgs(), _imgs())


def test_roc_auc_ranks_and_ties():
    from pushgrasp.learn.train import roc_auc

    label = np.array([False, False, True, True])
    assert roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), label) == 0.75
    assert roc_auc(np.array([0.1, 0.2, 0.3, 0.4]), label) == 1.0
    assert roc_auc(np.ones(4), label) == 0.5
    assert np.isnan(roc_auc(np.ones(2), np.array([True, True])))
