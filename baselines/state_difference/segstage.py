"""Cart's Seg-Net as a stage of the single-input baselines (State Difference, Associated Points).

Training uses Cart's network (:class:`baselines.cart.segnet.SegNet`) and loss
(:func:`baselines.cart.losses.seg_loss`, Eq. 1-2) unchanged; inference clusters with Cart's
:func:`baselines.cart.clustering.cluster_parts`. A method may instead take the Seg-Net of an
earlier checkpoint (``segnet_from``: a checkpoint or training folder of ``cart``,
``state-difference`` or ``associated-points``), so that the baselines can share one Seg-Net, as
in the paper, where both reuse Cart's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from baselines.cart.clustering import Clusters, cluster_parts
from baselines.cart.config import CartConfig, ClusterConfig, SegNetConfig
from baselines.cart.losses import seg_loss
from baselines.cart.segnet import SegNet
from baselines.common.train_data import Batch
from baselines.common.training import load_state
from cartbench.errors import CartbenchError


def seg_step(segnet: SegNet, batch: Batch, device: str = "cpu") -> dict[str, torch.Tensor]:
    out = segnet(batch.tensor("points", device))
    return seg_loss(out, batch.tensor("movable", device), batch.tensor("state", device),
                    batch.tensor("offset", device))


@dataclass
class Segmented:
    """One cloud after Seg-Net: clusters (labels 0..M, with the per-point predicted states)
    and the per-point movable probability."""

    clusters: Clusters
    movable_prob: np.ndarray

    def part_points(self, points: np.ndarray, index: int) -> np.ndarray:
        return self.clusters.part_of_point(points, int(index))

    def part_state(self, idx: np.ndarray) -> float:
        """Median predicted state of points ``idx`` (Cart's per-part vote)."""
        return self.clusters.state_of(idx) if len(idx) else 0.0


@torch.no_grad()
def segment(segnet: SegNet, points: np.ndarray, cluster: ClusterConfig,
            device: str = "cpu") -> list[Segmented]:
    """Seg-Net + clustering of clouds ``points`` (B, N, 3) (D, sample frame)."""
    segnet.eval()
    out = segnet(torch.from_numpy(np.asarray(points, np.float32)).to(device))
    prob = out.movable_prob.cpu().double().numpy()
    off = out.offset.cpu().double().numpy()
    st = out.state.cpu().double().numpy()
    res = []
    for i in range(len(points)):
        pts = np.asarray(points[i], np.float64)
        cl = cluster_parts(pts, prob[i], off[i], st[i], cluster.radius, cluster.min_points)
        res.append(Segmented(cl, prob[i]))
    return res


def load_segnet_weights(path: str | Path, expected: SegNetConfig | None = None) -> dict:
    """The Seg-Net state dict of a checkpoint (or training folder) of one of these baselines
    or of ``cart`` / ``cart-no-ttsa`` (their ``cart.pt``; a Cart run checkpointed after its
    Seg-Net stage is enough).

    ``expected``: the Seg-Net configuration the weights must have been trained with; a Cart
    checkpoint records its own, and one that differs (say, another voxel size, which the
    weights' shapes alone would not reveal) is refused.
    """
    from cartbench.harness.checkpoints import read_checkpoint

    ckpt = read_checkpoint(path)
    cart_file = Path(ckpt.state_dir) / "cart.pt"
    if cart_file.is_file():
        return _cart_segnet_weights(cart_file, expected)
    weights, _ = load_state(ckpt.state_dir)
    if "segnet" not in weights:
        raise CartbenchError(f"{path}: checkpoint of {ckpt.meta['method']!r} holds no Seg-Net "
                             f"(expected one of cart, state-difference or associated-points)")
    return weights["segnet"]


def _cart_segnet_weights(cart_file: Path, expected: SegNetConfig | None) -> dict:
    from baselines.cart.checkpoint import read_weights

    blob = read_weights(cart_file)
    weights = blob["segnet"]
    if expected is not None:
        stored_cfg = CartConfig.from_dict(blob["config"]).segnet
        if stored_cfg != expected:
            raise CartbenchError(
                f"{cart_file}: expected a Seg-Net trained with {expected}, but this Cart "
                f"checkpoint's Seg-Net has {stored_cfg}; share a Seg-Net of the same recipe")
    return weights
