"""Export the inference part of a trained CVAE to a TorchScript file (only what inference needs).

    python -m offline.planner.export --checkpoint logs/planner/zara1-stl/best.pt \
        --out services/planner/models/zara1_stl.pt

The file holds E_ego, E_ped, E_goal and D_latent (``PlannerNet``) plus a
``meta.json`` extra file (config, limits, val metrics). Loaders need only
``torch.jit.load``; no project model class is imported (see services/planner/social_planner.py).

TorchScript records where each scripted function's source came from: absolute paths of this
checkout and of the virtual environment. A committed model must not carry one machine's
layout, so every export is scrubbed (``scrub_machine_paths``): in the code records, repository
files become relative paths and library files ``site-packages/...``; the ``*.debug_pkl`` source
tables (pickles, which this project never reads or writes) are left out, at the cost of source
lines in TorchScript's own error messages. ``--scrub FILE...`` does that to existing files.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import site
import sys
import tempfile
from pathlib import Path
from typing import Any

import torch

from offline.planner.model import ModelConfig, SocialCVAE
from shared.limits import LIMITS_PATH, load_limits

MAX_FILE_BYTES = 5 * 1024 * 1024
REPO_ROOT = Path(__file__).resolve().parents[2]


def _machine_prefixes() -> list[tuple[str, str]]:
    """(absolute prefix, replacement), longest first: site-packages dirs, then the repository."""
    libs = {p for p in [*site.getsitepackages(), site.getusersitepackages(), *sys.path] if p.endswith("site-packages")}
    out = [(str(Path(p).resolve()) + os.sep, "site-packages/") for p in libs]
    out += [(p + os.sep, "site-packages/") for p in libs]
    out.append((str(REPO_ROOT) + os.sep, ""))
    return sorted(set(out), key=lambda kv: -len(kv[0]))


def _scrub(text: str, prefixes: list[tuple[str, str]]) -> str:
    for prefix, repl in prefixes:
        text = text.replace(prefix, repl)
    return text


def scrub_machine_paths(path: str | Path) -> int:
    """Rewrite a TorchScript archive without this machine's absolute paths; returns records changed.

    Source records (``code/*.py``) and ``extra/meta.json`` are rewritten, ``*.debug_pkl`` records
    dropped (``torch.jit.load`` does not need them), tensors copied byte for byte. The archive is
    written with PyTorch's own writer (it aligns tensor records) and replaces the file only once
    complete.
    """
    path = Path(path)
    prefixes = _machine_prefixes()
    reader = torch._C.PyTorchFileReader(str(path))
    changed = 0
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        out = Path(tmp) / path.name  # same basename: the archive's folder name inside the zip
        writer = torch._C.PyTorchFileWriter(str(out))
        for name in reader.get_all_records():
            if name.endswith(".debug_pkl"):
                changed += 1
                continue
            data = reader.get_record(name)
            new = data
            if name.endswith((".py", ".json")):
                new = _scrub(data.decode(), prefixes).encode()
            if new != data:
                changed += 1
            writer.write_record(name, new, len(new))
        writer.write_end_of_file()
        del writer
        os.replace(out, path)
    return changed


def model_from_checkpoint(path: str | Path, limits_path: str | Path = LIMITS_PATH) -> tuple[SocialCVAE, dict[str, Any]]:
    """Rebuild the eager model from a ``best.pt``/``checkpoint.pt`` (tensors + plain data only)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    cfg_dict = dict(ckpt["model_config"])
    for k, v in cfg_dict.items():
        if isinstance(v, list):
            cfg_dict[k] = tuple(v)
    model = SocialCVAE(ModelConfig(**cfg_dict), load_limits(limits_path))
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model, ckpt


def export_planner(
    model: SocialCVAE, out: str | Path, meta: dict[str, Any], limits_path: str | Path = LIMITS_PATH
) -> Path:
    """Script ``model.planner`` and save it with ``meta.json``; refuse files over 5 MB."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    scripted = torch.jit.script(model.planner.eval())
    meta = {
        **meta,
        "model_config": dataclasses.asdict(model.cfg),
        "limits": dataclasses.asdict(load_limits(limits_path)),
        "inputs": "ego_past[B,8,2], neigh_past[B,N,8,2], neigh_mask[B,N], goal[B,2], z[B,K,zdim] (m, ego-centred)",
        "output": "paths[B,K,8,2] (m, ego-centred, 0.4 s spacing)",
    }
    torch.jit.save(scripted, str(out), _extra_files={"meta.json": json.dumps(meta, indent=1)})
    scrub_machine_paths(out)
    size = out.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{out}: {size} bytes exceeds the {MAX_FILE_BYTES} byte budget; shrink the model")
    return out


def read_meta(path: str | Path) -> dict[str, Any]:
    extra = {"meta.json": ""}
    torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    return json.loads(extra["meta.json"])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--limits", type=Path, default=LIMITS_PATH)
    ap.add_argument("--scrub", type=Path, nargs="+", metavar="FILE", help="only remove machine paths from these files")
    args = ap.parse_args(argv)
    if args.scrub:
        for f in args.scrub:
            print(f"{f}: {scrub_machine_paths(f)} records rewritten")
        return
    if args.checkpoint is None or args.out is None:
        ap.error("--checkpoint and --out are required (or --scrub FILE...)")
    model, ckpt = model_from_checkpoint(args.checkpoint, args.limits)
    path = export_planner(model, args.out, dict(ckpt.get("meta", {})), args.limits)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
