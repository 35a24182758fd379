"""Writing weights files: atomically, and updating the JSON ``meta`` of one in place."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch


def save_checkpoint(ck: dict, path: Path) -> None:
    """``torch.save`` ``ck`` to ``path`` through a temporary file, so no half-written file is
    left."""
    tmp = path.with_suffix(".tmp")
    torch.save(ck, tmp)
    os.replace(tmp, path)


def read_meta(path: Path) -> dict[str, Any]:
    """The ``meta`` JSON of the weights file ``path`` ({} when it has none)."""
    ck = torch.load(path, map_location="cpu", weights_only=True)
    return json.loads(ck.get("meta", "{}"))


def update_meta(path: Path, updates: dict[str, Any], drop: Iterable[str] = ()) -> None:
    """Set the ``updates`` keys in the ``meta`` JSON of the weights file ``path`` and remove
    the ``drop`` keys (the model's weights and the other keys unchanged; rewritten
    atomically)."""
    ck = torch.load(path, map_location="cpu", weights_only=True)
    meta = json.loads(ck.get("meta", "{}"))
    for key in drop:
        meta.pop(key, None)
    meta.update(updates)
    ck["meta"] = json.dumps(meta)
    save_checkpoint(ck, path)
