"""Training objectives of the guidance-map generator.

After J. Li et al., "Lightweight Neural Path Planning", Sec. III-C, eq. (1)-(4):

``L = lambda1 * L_cGAN + lambda2 * L_L1 + lambda3 * L_DSC``

* :class:`GANLoss` -- the conditional-GAN term with ``BCEWithLogitsLoss`` on
  PatchGAN logits; callers say *real* or *fake* and never build label tensors.
* :func:`l1_loss` -- mean absolute error between probabilities and the target.
* :func:`dice_loss` -- the standard soft Dice loss (F. Milletari et al., 2016)
  ``1 - (2 * sum(p * y) + s) / (sum(p) + sum(y) + s)`` per sample, averaged over the
  batch. The paper's printed eq. (3), ``1 - (2(1-p)p.y + g) / ((1-p)p.y + g)``, is
  garbled (it is not a Dice coefficient and is not bounded in [0, 1]); we use the
  standard form it cites.
* :func:`cldice_loss` -- optional connectivity term (S. Shit et al., "clDice", CVPR 2021):
  soft skeletons by iterated min/max pooling; the loss rewards a predicted skeleton that
  lies inside the target and a target skeleton covered by the prediction, i.e. unbroken
  paths, which is what the planner needs from the guidance map.
* :class:`GeneratorObjective` -- the weighted sum for the generator step.

:class:`GANLoss` has three modes: ``"bce"`` (the paper's, pix2pix's vanilla GAN),
``"lsgan"`` (least squares, X. Mao et al., 2017) and ``"hinge"``; LSGAN and hinge give
the generator useful gradients when D is confident, where BCE saturates.

Default weights (the paper gives none): ``lambda_gan = 1`` and ``lambda_l1 = 100`` as
in pix2pix, and ``lambda_dice = 10``. Reasoning: the mean-L1 gradient per pixel is
``lambda_l1 / N``, while the Dice gradient on a path pixel is about
``lambda_dice / (f N)`` for a path covering a fraction ``f`` of the map; with
``f ~ 0.1`` a Dice weight of 10 doubles the push on the rare path pixels, which is the
class-imbalance correction the paper motivates the term with, without letting it
dominate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "GAN_MODES",
    "GANLoss",
    "GeneratorObjective",
    "LossWeights",
    "cldice_loss",
    "dice_loss",
    "l1_loss",
    "soft_skeleton",
]

#: :class:`GANLoss` modes.
GAN_MODES: tuple[str, ...] = ("bce", "lsgan", "hinge")


class GANLoss(nn.Module):
    """Adversarial loss on discriminator logits against all-real / all-fake labels.

    Args:
        real_label: target value for real inputs (below 1: one-sided label smoothing;
            give it to the discriminator's loss only).
        fake_label: target value for fake inputs.
        mode: ``"bce"`` (binary cross-entropy on logits), ``"lsgan"`` (squared error of
            the raw output against the label) or ``"hinge"`` (D: ``relu(1 - s)`` on real,
            ``relu(1 + s)`` on fake, labels unused; G: ``-s``, :meth:`generator`).
    """

    def __init__(self, real_label: float = 1.0, fake_label: float = 0.0, mode: str = "bce") -> None:
        super().__init__()
        if mode not in GAN_MODES:
            raise ValueError(f"unknown GAN mode {mode!r}; expected one of {', '.join(GAN_MODES)}")
        self.real_label = float(real_label)
        self.fake_label = float(fake_label)
        self.mode = mode

    def forward(self, logits: torch.Tensor, target_is_real: bool) -> torch.Tensor:
        """Loss of ``logits`` (any shape) against the real or fake label.

        Args:
            logits: discriminator output, e.g. ``(B, 1, N, N)``.
            target_is_real: ``True`` for real (ground truth) pairs or when training the
                generator to fool the discriminator, ``False`` for generated pairs.

        Returns:
            Scalar mean loss.
        """
        value = self.real_label if target_is_real else self.fake_label
        if self.mode == "lsgan":
            return ((logits - value) ** 2).mean()
        if self.mode == "hinge":  # margins, not labels: smoothing does not apply
            return F.relu(1.0 - logits).mean() if target_is_real else F.relu(1.0 + logits).mean()
        return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, value))

    def generator(self, logits: torch.Tensor) -> torch.Tensor:
        """The generator's adversarial loss on ``D(x, G(x))`` (no label smoothing)."""
        if self.mode == "hinge":
            return -logits.mean()
        if self.mode == "lsgan":
            return ((logits - 1.0) ** 2).mean()
        return F.binary_cross_entropy_with_logits(logits, torch.ones_like(logits))


def l1_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error.

    Args:
        pred: ``(B, 1, H, W)`` probabilities.
        target: ``(B, 1, H, W)`` targets in [0, 1].

    Returns:
        Scalar mean over all elements.
    """
    return (pred - target).abs().mean()


def dice_loss(pred: torch.Tensor, target: torch.Tensor, smooth: float = 1.0) -> torch.Tensor:
    """Soft Dice loss ``1 - (2 sum(p y) + s) / (sum(p) + sum(y) + s)`` per sample.

    Args:
        pred: ``(B, ...)`` probabilities.
        target: ``(B, ...)`` targets in [0, 1].
        smooth: smoothing ``s`` (> 0) that keeps empty prediction + empty target at
            loss 0 instead of 0/0.

    Returns:
        Scalar mean over the batch, in [0, 1].
    """
    p = pred.flatten(1)
    y = target.flatten(1)
    inter = (p * y).sum(dim=1)
    denom = p.sum(dim=1) + y.sum(dim=1)
    return (1.0 - (2.0 * inter + smooth) / (denom + smooth)).mean()


def soft_skeleton(x: torch.Tensor, iters: int = 5) -> torch.Tensor:
    """Soft morphological skeleton of ``(B, 1, H, W)`` probabilities (differentiable).

    Erosion is a 3 x 3 min-pool (a cross: the minimum of a 3 x 1 and a 1 x 3 min-pool),
    dilation a 3 x 3 max-pool; the skeleton collects ``x - open(x)`` over ``iters``
    erosions. Paths of the generator are about 3 cells wide, so a few iterations thin
    them to their centre lines.
    """

    def erode(t: torch.Tensor) -> torch.Tensor:
        a = -F.max_pool2d(-t, (3, 1), stride=1, padding=(1, 0))
        b = -F.max_pool2d(-t, (1, 3), stride=1, padding=(0, 1))
        return torch.minimum(a, b)

    def dilate(t: torch.Tensor) -> torch.Tensor:
        return F.max_pool2d(t, 3, stride=1, padding=1)

    skel = F.relu(x - dilate(erode(x)))
    for _ in range(iters):
        x = erode(x)
        delta = F.relu(x - dilate(erode(x)))
        skel = skel + F.relu(delta - skel * delta)
    return skel


def cldice_loss(
    pred: torch.Tensor, target: torch.Tensor, iters: int = 5, smooth: float = 1.0
) -> torch.Tensor:
    """``1 - clDice``: topology precision / sensitivity of soft skeletons (mean over batch).

    Args:
        pred: ``(B, 1, H, W)`` probabilities.
        target: ``(B, 1, H, W)`` targets in [0, 1].
        iters: skeleton iterations (:func:`soft_skeleton`).
        smooth: smoothing of both ratios.

    Returns:
        Scalar in [0, 1]; 0 when each skeleton lies inside the other mask.
    """
    sp = soft_skeleton(pred, iters).flatten(1)
    st = soft_skeleton(target, iters).flatten(1)
    p = pred.flatten(1)
    y = target.flatten(1)
    tprec = ((sp * y).sum(1) + smooth) / (sp.sum(1) + smooth)
    tsens = ((st * p).sum(1) + smooth) / (st.sum(1) + smooth)
    return (1.0 - 2.0 * tprec * tsens / (tprec + tsens)).mean()


@dataclass(frozen=True)
class LossWeights:
    """Weights of the generator objective (see module docstring for the defaults).

    Attributes:
        gan: ``lambda1``, adversarial term (0 disables the discriminator).
        l1: ``lambda2``, L1 term.
        dice: ``lambda3``, Dice term.
        dice_smooth: smoothing of the Dice loss.
        cldice: weight of the clDice connectivity term (0 = off, the default).
        gan_mode: the generator's adversarial loss, one of :data:`GAN_MODES`.
    """

    gan: float = 1.0
    l1: float = 100.0
    dice: float = 10.0
    dice_smooth: float = 1.0
    cldice: float = 0.0
    gan_mode: str = "bce"

    def to_dict(self) -> dict[str, float]:
        """Plain dict."""
        return asdict(self)


class GeneratorObjective(nn.Module):
    """``lambda1 * L_GAN(D(x, G(x)) -> real) + lambda2 * L1 + lambda3 * Dice``.

    Args:
        weights: the lambdas.
    """

    def __init__(self, weights: LossWeights | None = None) -> None:
        super().__init__()
        self.weights = weights or LossWeights()
        self.gan = GANLoss(mode=self.weights.gan_mode)

    def forward(
        self,
        pred: torch.Tensor,
        target: torch.Tensor,
        fake_logits: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Total generator loss and its parts.

        Args:
            pred: ``(B, 1, H, W)`` generated probabilities.
            target: ``(B, 1, H, W)`` ground truth in [0, 1].
            fake_logits: discriminator logits on ``(x, pred)``; ``None`` (or
                ``weights.gan == 0``) skips the adversarial term.

        Returns:
            ``(total, parts)`` where ``total`` is a scalar tensor and ``parts`` maps
            ``"gan"``, ``"l1"``, ``"dice"``, ``"cldice"``, ``"total"`` to floats (unweighted
            parts, weighted total; ``cldice`` is 0 when its weight is).
        """
        w = self.weights
        l1 = l1_loss(pred, target)
        dice = dice_loss(pred, target, w.dice_smooth)
        total = w.l1 * l1 + w.dice * dice
        cl_value = 0.0
        if w.cldice != 0:
            cl = cldice_loss(pred, target)
            total = total + w.cldice * cl
            cl_value = float(cl.detach())
        gan_value = 0.0
        if fake_logits is not None and w.gan != 0:
            gan = self.gan.generator(fake_logits)
            total = total + w.gan * gan
            gan_value = float(gan.detach())
        parts = {
            "gan": gan_value,
            "l1": float(l1.detach()),
            "dice": float(dice.detach()),
            "cldice": cl_value,
            "total": float(total.detach()),
        }
        return total, parts
