"""Layers: attention kinds, positional encodings, blocks. One registry per component kind."""

from ablate.nn.attention import ATTENTION, spatial_softmax
from ablate.nn.posenc import POSENC, fourier_basis
from ablate.nn.registry import Registry

__all__ = ["ATTENTION", "POSENC", "Registry", "fourier_basis", "spatial_softmax"]
