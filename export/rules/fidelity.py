"""Fidelity of the crisp reading: how often the hard network's sign agrees with the soft one's
on validation windows, and their mean difference (docs/method.md §5)."""

from __future__ import annotations

from typing import Any

import numpy as np

from export.rules.extract import _no_grad


@_no_grad
def fidelity(model: Any, signals: Any, batch: int = 64) -> dict[str, Any]:
    """Crisp (hard) vs soft network on windows ``signals`` [N, T, S]: per member and for the
    ensemble, the fraction of windows where the signs agree and the mean |soft − crisp|."""
    import torch

    x = torch.as_tensor(np.asarray(signals, dtype=np.float32))
    was_training = model.training
    model.eval()
    try:
        soft, crisp = [], []
        for i in range(0, len(x), batch):
            s, m = model(x[i : i + batch])
            h, hm = model(x[i : i + batch], hard=True)
            soft.append(torch.cat([s[:, None], m], 1))  # [B, 1 + M]: ensemble, members
            crisp.append(torch.cat([h[:, None], hm], 1))
    finally:
        model.train(was_training)

    def stats(col: int) -> dict[str, float | None]:
        import torch

        if not soft:
            return {"sign_agreement": None, "mean_abs_diff": None}
        a, b = torch.cat(soft)[:, col].double(), torch.cat(crisp)[:, col].double()
        return {
            "sign_agreement": float((torch.sign(a) == torch.sign(b)).double().mean()),
            "mean_abs_diff": float((a - b).abs().mean()),
        }

    return {
        "windows": len(x),
        "ensemble": stats(0),
        "members": [stats(1 + m) for m in range(model.members)],
    }
