"""Social-STGCNN (Mohamed et al., CVPR 2020): one spatio-temporal graph convolution over the
observed scene graph, then temporal extrapolator convolutions (TXP-CNN) that map the 8 observed
steps to 12 predicted ones.

Tensors of one scene: node features ``v`` (8, N, 2) [m per 0.4 s step] (the relative
displacements, :func:`predictor.social_stgcnn.graph.scene_graph`), one graph per observed step
``a`` (8, N, N); output (12, N, 5): per predicted step and agent the bivariate Gaussian of the
next displacement as (mu_x [m], mu_y [m], log sigma_x, log sigma_y, atanh rho).

The network, as the released checkpoints were trained:

* ST-GCN layer: a 1x1 convolution 2 -> 5 channels, then at every step t the graph product
  ``x_t @ a_t`` (node j receives sum_i x_ti a_tij); then batch norm, PReLU, a temporal
  convolution (kernel 3 over the steps, padding 1), batch norm; plus a residual branch
  (1x1 convolution 2 -> 5, batch norm); then PReLU.
* The (5 channels, 8 steps, N) result is *reshaped* (a view of the same memory, not a
  transpose) to (8 channels, 5, N), as in the authors' code, and the steps become channels.
* TXP-CNN: a 3x3 convolution 8 -> 12 channels with PReLU, then three 3x3 convolutions
  12 -> 12 with PReLU and a residual sum, then the output 3x3 convolution 12 -> 12, reshaped
  back the same way to (5, 12, N).

The released files hold a fifth TXP-CNN convolution and PReLU (``tpcnns.4``, ``prelus.4``)
that the authors' forward never reaches (its residual loop stops one layer short); they are
kept here as ``unused_txp`` so the files load strictly and the size matches the paper's:
7,563 trainable parameters, 7,596 numbers with the three batch norms' running statistics.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from predictor.history import OBS_LEN, PRED_LEN

FEATURES = 2  #: node features: the displacement (dx, dy) [m]
OUTPUT_FEATURES = 5  #: mu_x, mu_y, log sigma_x, log sigma_y, atanh rho
KERNEL_SIZE = 3  #: temporal kernel of the ST-GCN and of every TXP-CNN convolution
TXP_LAYERS = 5  #: TXP-CNN convolutions before the output one, as configured (one never runs)


class SpatioTemporalGraphConv(nn.Module):
    """The ST-GCN layer: graph convolution, temporal convolution, residual branch."""

    def __init__(self, in_channels: int = FEATURES, out_channels: int = OUTPUT_FEATURES,
                 kernel_size: int = KERNEL_SIZE) -> None:
        super().__init__()
        self.graph_conv = nn.Conv2d(in_channels, out_channels, 1)
        self.norm_in = nn.BatchNorm2d(out_channels)
        self.act_in = nn.PReLU()
        self.temporal_conv = nn.Conv2d(out_channels, out_channels, (kernel_size, 1),
                                       padding=((kernel_size - 1) // 2, 0))
        self.norm_out = nn.BatchNorm2d(out_channels)
        self.residual_conv = nn.Conv2d(in_channels, out_channels, 1)
        self.residual_norm = nn.BatchNorm2d(out_channels)
        self.act_out = nn.PReLU()

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``x`` (B, C_in, T, N), ``a`` (T, N, N) -> (B, C_out, T, N)."""
        shortcut = self.residual_norm(self.residual_conv(x))
        y = torch.einsum("bctv,tvw->bctw", self.graph_conv(x), a)
        y = self.norm_out(self.temporal_conv(self.act_in(self.norm_in(y))))
        return self.act_out(y + shortcut)


class SocialStgcnn(nn.Module):
    """Social-STGCNN with the released checkpoints' configuration (1 ST-GCN, 5 TXP-CNN)."""

    def __init__(self, t_obs: int = OBS_LEN, t_pred: int = PRED_LEN) -> None:
        super().__init__()
        self.t_obs = t_obs
        self.t_pred = t_pred
        self.stgcn = SpatioTemporalGraphConv()
        self.txp_in = nn.Conv2d(t_obs, t_pred, KERNEL_SIZE, padding=1)
        self.txp = nn.ModuleList(
            nn.Conv2d(t_pred, t_pred, KERNEL_SIZE, padding=1) for _ in range(TXP_LAYERS - 2))
        self.unused_txp = nn.Conv2d(t_pred, t_pred, KERNEL_SIZE, padding=1)
        self.txp_out = nn.Conv2d(t_pred, t_pred, KERNEL_SIZE, padding=1)
        self.act_txp_in = nn.PReLU()
        self.act_txp = nn.ModuleList(nn.PReLU() for _ in range(TXP_LAYERS - 2))
        self.unused_act = nn.PReLU()

    def forward(self, v: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """``v`` (T_o, N, 2) [m], ``a`` (T_o, N, N) -> (T_p, N, 5), one scene."""
        if v.ndim != 3 or v.shape[0] != self.t_obs or v.shape[2] != FEATURES:
            raise ValueError(f"v must have shape ({self.t_obs}, N, {FEATURES}), got {tuple(v.shape)}")
        n = v.shape[1]
        if tuple(a.shape) != (self.t_obs, n, n):
            raise ValueError(f"a must have shape ({self.t_obs}, {n}, {n}), got {tuple(a.shape)}")
        x = self.stgcn(v.permute(2, 0, 1).unsqueeze(0), a)  # (1, 5, T_o, N)
        x = x.reshape(1, self.t_obs, OUTPUT_FEATURES, n)  # the authors' view: steps as channels
        x = self.act_txp_in(self.txp_in(x))
        for conv, act in zip(self.txp, self.act_txp, strict=True):
            x = act(conv(x)) + x
        x = self.txp_out(x).reshape(1, OUTPUT_FEATURES, self.t_pred, n)
        return x[0].permute(1, 2, 0)


#: released checkpoint parameter prefix -> this module's, for every entry of the files
CHECKPOINT_NAMES: dict[str, str] = {
    "st_gcns.0.gcn.conv.": "stgcn.graph_conv.",
    "st_gcns.0.tcn.0.": "stgcn.norm_in.",
    "st_gcns.0.tcn.1.": "stgcn.act_in.",
    "st_gcns.0.tcn.2.": "stgcn.temporal_conv.",
    "st_gcns.0.tcn.3.": "stgcn.norm_out.",
    "st_gcns.0.residual.0.": "stgcn.residual_conv.",
    "st_gcns.0.residual.1.": "stgcn.residual_norm.",
    "st_gcns.0.prelu.": "stgcn.act_out.",
    "tpcnns.0.": "txp_in.",
    **{f"tpcnns.{k}.": f"txp.{k - 1}." for k in range(1, TXP_LAYERS - 1)},
    f"tpcnns.{TXP_LAYERS - 1}.": "unused_txp.",
    "tpcnn_ouput.": "txp_out.",  # sic: the released files' spelling
    "prelus.0.": "act_txp_in.",
    **{f"prelus.{k}.": f"act_txp.{k - 1}." for k in range(1, TXP_LAYERS - 1)},
    f"prelus.{TXP_LAYERS - 1}.": "unused_act.",
}


def from_checkpoint_names(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A released checkpoint's state dict under this module's parameter names; ``ValueError``
    naming the first entry no prefix of :data:`CHECKPOINT_NAMES` covers."""
    out: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        prefix = next((p for p in CHECKPOINT_NAMES if key.startswith(p)), None)
        if prefix is None:
            raise ValueError(f"unexpected entry {key!r} in a Social-STGCNN checkpoint")
        out[CHECKPOINT_NAMES[prefix] + key[len(prefix):]] = value
    return out
