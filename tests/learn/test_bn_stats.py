"""benchmarks/bn_stats.py: the BatchNorm statistics it scores a run's weights with."""

import numpy as np
import torch

from pushgrasp.learn.model import MultiTaskNet, to_tensor
from tests.helpers import benchmark_script


def _script():
    return benchmark_script("bn_stats")


def _net_and_rows():
    torch.manual_seed(0)
    net = MultiTaskNet("small", tasks=("grasp",), head_norm=True).eval()
    rng = np.random.default_rng(0)
    rows = {"images": rng.integers(0, 256, (128, 64, 64, 3), dtype=np.uint8)}
    return net, rows


def test_re_estimated_statistics_are_the_training_rows_own_and_leave_the_weights():
    s = _script()
    net, rows = _net_and_rows()
    before = {k: v.clone() for k, v in net.named_parameters()}
    fresh = s.re_estimated(net, rows, batches=1, dropout=False)  # one batch of 128 of 128 rows: all of them
    with torch.no_grad():
        conv1 = net.tower[0](to_tensor(rows["images"], "cpu"))
    first_bn = s.bn_layers(fresh)[0]
    assert torch.allclose(first_bn.running_mean, conv1.mean(dim=(0, 2, 3)), atol=1e-5)
    assert torch.allclose(first_bn.running_var, conv1.var(dim=(0, 2, 3)), rtol=1e-4)
    assert not fresh.training
    for k, v in fresh.named_parameters():
        assert torch.equal(v, before[k]), k
    # the net it was given keeps its own (initial) averages
    assert torch.equal(s.bn_layers(net)[0].running_mean, torch.zeros_like(first_bn.running_mean))


def test_dropout_changes_only_the_statistics_after_it():
    s = _script()
    net, rows = _net_and_rows()
    on = s.bn_layers(s.re_estimated(net, rows, batches=1, dropout=True))
    off = s.bn_layers(s.re_estimated(net, rows, batches=1, dropout=False))
    # the tower's three and the head's first come before any dropout; the head's second after one
    for a, b in zip(on[:4], off[:4], strict=True):
        assert torch.allclose(a.running_var, b.running_var, rtol=1e-5)
    assert not torch.allclose(on[4].running_var, off[4].running_var, rtol=1e-2)


def test_batch_statistics_are_a_train_mode_pass_without_dropout():
    s = _script()
    net, rows = _net_and_rows()
    x = to_tensor(rows["images"][:32], "cpu")
    ref = MultiTaskNet("small", tasks=("grasp",), head_norm=True)
    ref.load_state_dict(net.state_dict())
    ref.train()
    for m in ref.modules():
        if isinstance(m, torch.nn.Dropout):
            m.eval()
    with torch.no_grad():
        assert torch.allclose(s.batch_stats(net).grasp(x), ref.grasp(x), atol=1e-5)
