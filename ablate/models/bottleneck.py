"""The attentional bottleneck (paper sec. 3.2, Fig. 1): z = pool_i g_MLP([a_i; v_i]) over the attended features,
tiled onto F_S, the features of a second FeatureNet that sees only the dense subset S. The pooling kinds are a
registry: each entry builds a module, and the tests parametrised over POOLING cover a new one automatically."""

from __future__ import annotations

import torch
from torch import nn

from ablate.nn.attention import attend
from ablate.nn.registry import Registry

POOLING: Registry[nn.Module] = Registry("pooling")


class Pool(nn.Module):
    """g (B, z, h, w), alpha (B, h, w) -> z (B, z). `attended`: g sees a_i = l alpha_i f_i (True) or f_i."""

    attended = True


@POOLING.register("mean")
class MeanPool(Pool):
    """The paper's text: "an average pooling layer"."""

    def forward(self, g: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        return g.mean((2, 3))


@POOLING.register("sum")
class SumPool(Pool):
    """The paper's eq. 2; with 576 cells it makes z large and training unstable here."""

    def forward(self, g: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        return g.sum((2, 3))


@POOLING.register("weighted")
class WeightedPool(Pool):
    """z = sum_i alpha_i g([f_i; v_i]): attention weights the pooling instead of the features."""

    attended = False

    def forward(self, g: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        return (g * alpha.unsqueeze(1)).sum((2, 3))


@POOLING.register("max")
class MaxPool(Pool):
    """z = max_i g([a_i; v_i]): each channel of z keeps its strongest cell (not in the paper)."""

    def forward(self, g: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        return g.amax((2, 3))


class Bottleneck(nn.Module):
    def __init__(self, c_in: int, hidden: int, z_dim: int, pool: Pool, posenc: nn.Module, dense: nn.Module) -> None:
        super().__init__()
        self.pool, self.posenc, self.dense = pool, posenc, dense  # dense: FeatureNet_S
        self.g = nn.Sequential(nn.Conv2d(c_in + posenc.channels, hidden, 1), nn.ReLU(inplace=True),
                               nn.Conv2d(hidden, z_dim, 1))  # g_MLP, per location

    def forward(self, f: torch.Tensor, alpha: torch.Tensor, dense_inputs: torch.Tensor) -> torch.Tensor:
        """f (B, C, h, w) features, alpha (B, h, w) attention, dense_inputs (B, |S|, H, W) -> (B, d + z, h, w)."""
        h, w = f.shape[-2:]
        a = attend(alpha, f) if self.pool.attended else f
        z = self.pool(self.g(self.posenc(a)), alpha)  # (B, z)
        return torch.cat([self.dense(dense_inputs), z[:, :, None, None].expand(-1, -1, h, w)], 1)
