"""The network of docs/method.md §3: sizes, the paper's parameter count, the dot-product similarity."""

from __future__ import annotations

import torch

from dme.model.config import ModelConfig
from dme.model.network import DMENetwork, parameter_count


def test_parameter_count_is_the_papers() -> None:
    assert parameter_count(DMENetwork(ModelConfig(pc_dim=2000, lang_dim=231, traj_dim=150))) == 616_175


def test_parameter_count_follows_the_input_sizes() -> None:
    # the real pack: 1000-d grid; every input unit adds one weight per first-layer unit
    n = parameter_count(DMENetwork(ModelConfig(pc_dim=1000, lang_dim=200)))
    assert n == 616_175 - 1000 * 250 - 31 * 150


def test_shapes_and_similarity_is_a_dot_product() -> None:
    torch.manual_seed(0)
    net = DMENetwork(ModelConfig(pc_dim=2000, lang_dim=231)).eval()
    pc, bow, traj = torch.rand(4, 2000), torch.rand(4, 231), torch.rand(7, 150)
    z_pl, z_t = net.embed_pl(pc, bow), net.embed_traj(traj)
    assert z_pl.shape == (4, 25) and z_t.shape == (7, 25)
    s = net(pc, bow, traj)
    assert s.shape == (4, 7)
    torch.testing.assert_close(s[2, 5], (z_pl[2] * z_t[5]).sum())


def test_h2_pl_is_the_sum_of_the_two_branches() -> None:
    torch.manual_seed(0)
    net = DMENetwork(ModelConfig(pc_dim=30, lang_dim=10)).eval()
    pc, bow = torch.rand(3, 30), torch.rand(3, 10)
    expected = torch.relu(net.pc2(torch.relu(net.pc1(pc))) + net.lang2(torch.relu(net.lang1(bow))))
    torch.testing.assert_close(net.h2_pl(pc, bow), expected)
