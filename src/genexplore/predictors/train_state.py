"""The trainer's resumable state in one file that can be read without running code.

``checkpoint.safetensors`` (written by :func:`save_state`, read by :func:`load_state`) is a
safetensors file: the tensors (model weights, EMA weights, optimizer moments, RNG states) are
its tensors, named ``<group>/<key>``, and everything else (step, wall time, data position, the
configs, the optimizer's hyper-parameters) is JSON in the file's metadata header.  Safetensors
is a length-prefixed JSON header followed by raw tensor bytes; reading it never calls into
objects named by the file, unlike a pickle (``torch.save``), where a crafted file runs code of
its author's choosing the moment it is loaded.

The optimizer's ``state_dict`` is split the same way (:func:`split_optimizer_state` /
:func:`join_optimizer_state`): its per-parameter tensors go to the tensor part, its parameter
groups and any non-tensor per-parameter values to the JSON part.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from genexplore.core.errors import DataError
from genexplore.core.fileio import atomic_path, parse_json

STATE_FORMAT = "genexplore-trainer-state-v1"
#: The tensor groups a trainer state may hold.
GROUPS = ("model", "ema", "optimizer", "rng")


def save_state(path: str | Path, tensors: dict[str, dict[str, Any]], meta: dict[str, Any]) -> Path:
    """Write ``{group: {key: tensor}}`` and the JSON-ready ``meta`` to ``path`` atomically."""
    from safetensors.torch import save_file

    flat = {}
    for group, named in tensors.items():
        for key, tensor in named.items():
            flat[f"{group}/{key}"] = tensor.detach().cpu().contiguous()
    header = {"format": STATE_FORMAT, "state": json.dumps(meta)}
    with atomic_path(path) as tmp:
        save_file(flat, str(tmp), metadata=header)
    return Path(path)


def load_state(
    path: str | Path, required: tuple[str, ...] = ()
) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """``({group: {key: tensor}}, meta)`` of a file written by :func:`save_state`.

    A file that is not one (truncated, zeroed, a pickle, another format) or whose JSON part
    lacks one of the ``required`` keys raises :class:`DataError` naming the file.
    """
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    try:
        with safe_open(str(path), framework="pt", device="cpu") as fh:
            header = fh.metadata() or {}
            flat = {key: fh.get_tensor(key) for key in fh.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise DataError(f"cannot read training checkpoint {path}: {exc}") from None
    if header.get("format") != STATE_FORMAT:
        raise DataError(
            f"{path} is not a genexplore training checkpoint (format {header.get('format')!r}, "
            f"expected {STATE_FORMAT!r})"
        )
    meta = parse_json(header.get("state", ""), f"training checkpoint {path}: its state", error=DataError)
    if not isinstance(meta, dict):
        raise DataError(f"training checkpoint {path}: its state is no JSON object")
    missing = [k for k in required if k not in meta]
    if missing:
        raise DataError(f"training checkpoint {path} lacks {', '.join(map(repr, missing))}")
    groups: dict[str, dict[str, Any]] = {g: {} for g in GROUPS}
    for name, tensor in flat.items():
        group, sep, key = name.partition("/")
        if not sep or group not in groups:
            raise DataError(f"training checkpoint {path} holds an unexpected tensor {name!r}")
        groups[group][key] = tensor
    return groups, meta


def split_optimizer_state(state: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A torch optimizer ``state_dict`` as ``(tensors, json_part)``."""
    import torch

    tensors: dict[str, Any] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, values in state["state"].items():
        for name, value in values.items():
            if torch.is_tensor(value):
                tensors[f"{pid}/{name}"] = value
            else:
                scalars.setdefault(str(pid), {})[name] = value
    return tensors, {"param_groups": state["param_groups"], "state": scalars}


def join_optimizer_state(tensors: dict[str, Any], part: Any, template: dict[str, Any],
                         source: Any) -> dict[str, Any]:
    """The optimizer ``state_dict`` back from :func:`split_optimizer_state`'s two parts.

    ``template`` is the fresh optimizer's own ``state_dict``: JSON turns tuples (AdamW's
    ``betas``) into lists, and they are turned back where the template has a tuple.
    """
    if not (isinstance(part, dict) and isinstance(part.get("param_groups"), list)
            and isinstance(part.get("state", {}), dict)):
        raise DataError(f"training checkpoint {source}: the optimizer state is malformed")
    groups = []
    for i, group in enumerate(part["param_groups"]):
        if not isinstance(group, dict):
            raise DataError(f"training checkpoint {source}: optimizer group {i} is malformed")
        like = template["param_groups"][i] if i < len(template["param_groups"]) else {}
        groups.append({k: tuple(v) if isinstance(like.get(k), tuple) and isinstance(v, list)
                       else v for k, v in group.items()})
    state: dict[int, dict[str, Any]] = {}
    for name, tensor in tensors.items():
        pid, _, key = name.partition("/")
        if not pid.isdigit() or not key:
            raise DataError(f"training checkpoint {source}: unexpected optimizer tensor {name!r}")
        state.setdefault(int(pid), {})[key] = tensor
    for pid, values in part.get("state", {}).items():
        if not str(pid).isdigit() or not isinstance(values, dict):
            raise DataError(f"training checkpoint {source}: the optimizer state is malformed")
        state.setdefault(int(pid), {}).update(values)
    return {"state": state, "param_groups": groups}
