"""The compiled dense layers: torch's forward pass, and the same bits on one core or on all."""

import math

import numpy as np
import pytest
import torch

from baselines import dense


def _layers(rng, sizes):
    return [(rng.normal(size=(m, k)) / math.sqrt(k), rng.normal(size=m) * 0.1)
            for k, m in zip(sizes[:-1], sizes[1:], strict=True)]


@pytest.mark.parametrize("act", ["tanh", "relu"])
def test_forward_is_torchs_mlp(act):
    rng = np.random.default_rng(0)
    layers = _layers(rng, [39, 64, 64, 4])
    h = rng.normal(size=(300, 39))
    net = []
    for i, (w, b) in enumerate(layers):
        lin = torch.nn.Linear(w.shape[1], w.shape[0]).double()
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        net.append(lin)
        if i < len(layers) - 1:
            net.append(torch.nn.Tanh() if act == "tanh" else torch.nn.ReLU())
    with torch.no_grad():
        want = torch.nn.Sequential(*net)(torch.from_numpy(h)).numpy()
    got = dense.forward(layers, dense.ACTIVATIONS[act], h)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_a_row_has_the_same_bits_alone_in_a_batch_and_on_every_core():
    """Large batches spread their output units over the cores: no output's sum changes."""
    rng = np.random.default_rng(1)
    layers = _layers(rng, [39, 64, 64, 4])
    h = rng.normal(size=(4 * dense.PARALLEL_ROWS, 39))
    batch = dense.forward(layers, 1, h)  # the parallel kernel
    alone = np.concatenate([dense.forward(layers, 1, h[i:i + 1]) for i in range(h.shape[0])])
    assert np.array_equal(batch, alone)
    serial = np.empty((64, h.shape[0]))
    w, b = layers[0]
    dense._units_serial(np.ascontiguousarray(h.T), w, b, 1, serial)
    parallel = np.empty_like(serial)
    dense._units_parallel(np.ascontiguousarray(h.T), w, b, 1, parallel)
    assert np.array_equal(serial, parallel)
