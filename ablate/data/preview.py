"""A PNG grid of cached samples: every channel, the expert's future and the cause mask."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ablate.data.dataset import DrivingDataset  # noqa: E402
from ablate.raster import CHANNELS, TARGETS, composite  # noqa: E402


def write_preview(ds: DrivingDataset, out: Path | str, n: int = 4) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = ds.meta()
    n = min(n, len(ds))
    cols = len(CHANNELS) + 3
    fig, axes = plt.subplots(n, cols, figsize=(cols * 1.35, n * 1.55), squeeze=False)
    for row in range(n):
        s = ds[row]
        inputs, targets = s["inputs"].numpy(), s["targets"].numpy()
        panels: list[tuple[np.ndarray, str, str | None]] = [(inputs[i], name, "gray") for i, name in enumerate(CHANNELS)]
        future = targets[[TARGETS.index(f"ego_box_k{k}") for k in range(1, 11) if f"ego_box_k{k}" in TARGETS]].max(0)
        panels.append((np.maximum(future, inputs[CHANNELS.index("ego_box")] // 2), "expert future", "viridis"))
        panels.append((targets[TARGETS.index("cause")], "cause mask", "magma"))
        panels.append((composite(inputs), "composite", None))
        for col, (img, title, cmap) in enumerate(panels):
            ax = axes[row, col]
            ax.imshow(img, cmap=cmap, vmin=0, vmax=255 if cmap else None, interpolation="nearest")
            ax.set_xticks([]), ax.set_yticks([])
            if row == 0:
                ax.set_title(title, fontsize=6)
        m = meta[row]
        causes = ", ".join(sorted({c["kind"] for c in m["causes"]}))
        axes[row, 0].set_ylabel(f"seed {m['seed']}\n{m['kind']}/{m['mode']}\n{causes}", fontsize=6)
    fig.tight_layout(pad=0.2)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
