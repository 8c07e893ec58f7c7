"""CVAE shapes, neighbour masking, safe decoder, TorchScript export == eager, training smoke + resume."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from offline.planner.export import MAX_FILE_BYTES, export_planner, model_from_checkpoint, read_meta
from offline.planner.metrics import robustness
from offline.planner.model import ModelConfig, SocialCVAE
from offline.planner.train import TrainConfig, train
from services.planner.stl import biped_specs
from shared.limits import load_limits

torch.set_num_threads(1)
SMALL = ModelConfig(
    enc_hidden=(32,), feat_dim=8, goal_hidden=(8,), goal_feat_dim=4, latent_hidden=(16,), zdim=4, dec_hidden=(32,)
)


def inputs(B: int = 3, N: int = 5, K: int = 6, zdim: int = 4, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    ego = torch.cumsum(0.3 * torch.randn(B, 8, 2, generator=g), dim=1)
    ego = ego - ego[:, -1:]
    return (
        ego,
        torch.randn(B, N, 8, 2, generator=g),
        torch.ones(B, N),
        3 * torch.randn(B, 2, generator=g),
        torch.randn(B, K, zdim, generator=g),
    )


def test_any_number_of_neighbours_and_padding_is_ignored() -> None:
    net = SocialCVAE(SMALL, load_limits()).planner.eval()
    ego, neigh, mask, goal, z = inputs()
    out = net(ego, neigh, mask, goal, z)
    assert out.shape == (3, 6, 8, 2)
    none = net(ego, neigh[:, :0], mask[:, :0], goal, z)  # zero neighbours
    assert none.shape == (3, 6, 8, 2) and torch.isfinite(none).all()
    padded = net(
        ego, torch.cat([neigh, 9 * torch.ones(3, 4, 8, 2)], 1), torch.cat([mask, torch.zeros(3, 4)], 1), goal, z
    )
    torch.testing.assert_close(padded, out)  # masked slots change nothing
    perm = net(ego, neigh[:, torch.randperm(5)], mask, goal, z)
    torch.testing.assert_close(perm, out, atol=1e-5, rtol=1e-5)  # the sum is order-free


def test_rotation_invariance() -> None:
    """Canonical heading frame: rotating the whole scene rotates the output."""
    net = SocialCVAE(SMALL, load_limits()).planner.eval()
    ego, neigh, mask, goal, z = inputs()
    a = 0.7
    R = torch.tensor([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    out = net(ego @ R.T, neigh @ R.T, mask, goal @ R.T, z)
    torch.testing.assert_close(out, net(ego, neigh, mask, goal, z) @ R.T, atol=1e-4, rtol=1e-4)


def test_safe_decoder_never_violates() -> None:
    torch.manual_seed(0)
    net = SocialCVAE(ModelConfig(decoder="safe", zdim=4), load_limits()).planner.eval()
    for layer in net.d_latent:  # large random weights: saturate the tanh/sigmoid on purpose
        if isinstance(layer, torch.nn.Linear):
            torch.nn.init.normal_(layer.weight, std=2.0)
    ego, neigh, mask, goal, z = inputs(B=64, K=20, zdim=4)
    out = net(ego, neigh, mask, goal, 3 * z)
    rho_v, rho_t = robustness(out, ego, goal, biped_specs())
    assert (rho_v > 0).all() and (rho_t > 0).all()


def test_torchscript_matches_eager(tmp_path: Path) -> None:
    for decoder in ("free", "safe"):
        model = SocialCVAE(ModelConfig(decoder=decoder), load_limits()).eval()
        path = export_planner(model, tmp_path / f"{decoder}.pt", {"split": "test"})
        assert path.stat().st_size <= MAX_FILE_BYTES
        scripted = torch.jit.load(str(path))
        args = inputs(B=2, N=7, K=20, zdim=model.cfg.zdim)
        torch.testing.assert_close(scripted(*args), model.planner(*args), atol=1e-6, rtol=1e-6)
        assert scripted.zdim == model.cfg.zdim and scripted.sample_sigma == pytest.approx(1.3)
        assert read_meta(path)["split"] == "test"
        # no absolute path of this checkout or its venv in the file (TorchScript records them)
        data = path.read_bytes()
        assert str(Path(__file__).resolve().parents[2]).encode() not in data
        assert sys.prefix.encode() not in data and b".debug_pkl" not in data


def write_split(root: Path, split: str = "zara1") -> None:
    rng = np.random.default_rng(0)
    for part, n_files in (("train", 2), ("val", 1), ("test", 1)):
        (root / split / part).mkdir(parents=True)
        for f in range(n_files):
            rows = []
            for p in range(6):
                start = int(rng.integers(0, 10))
                pos = rng.uniform(0, 8, 2)
                vel = rng.normal(0, 0.3, 2)
                for k in range(24):
                    pos = pos + vel
                    rows.append((10 * (start + k), p + 1, *pos))
            rows.sort(key=lambda r: (r[0], r[1]))
            (root / split / part / f"s{f}.txt").write_text("".join(f"{a}\t{b}\t{c}\t{d}\n" for a, b, c, d in rows))


def test_train_smoke_and_resume_is_exact(tmp_path: Path) -> None:
    write_split(tmp_path / "data")
    cfg = TrainConfig(split="zara1", epochs=2, batch_size=16, val_windows=20, prior_samples=1)
    full = train(cfg, tmp_path / "data", tmp_path / "a", SMALL, cache_dir=tmp_path / "c", progress=False)
    assert full["best_epoch"] in (1, 2) and math.isfinite(full["best_val"]["ade_best"])
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["split"] == "zara1"
    train(cfg, tmp_path / "data", tmp_path / "b", SMALL, cache_dir=tmp_path / "c", progress=False, stop_after=1)
    resumed = train(
        cfg, tmp_path / "data", tmp_path / "b", SMALL, resume=True, cache_dir=tmp_path / "c", progress=False
    )
    assert resumed["history"][-1]["val_ade_best"] == full["history"][-1]["val_ade_best"]
    a, _ = model_from_checkpoint(tmp_path / "a" / "checkpoint.pt")
    b, _ = model_from_checkpoint(tmp_path / "b" / "checkpoint.pt")
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        torch.testing.assert_close(va, vb, msg=k)
