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
* :class:`GeneratorObjective` -- the weighted sum for the generator step.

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

__all__ = ["GANLoss", "GeneratorObjective", "LossWeights", "dice_loss", "l1_loss"]


class GANLoss(nn.Module):
    """Binary cross-entropy on discriminator logits against all-real / all-fake labels.

    Args:
        real_label: target value for real inputs.
        fake_label: target value for fake inputs.
    """

    def __init__(self, real_label: float = 1.0, fake_label: float = 0.0) -> None:
        super().__init__()
        self.real_label = float(real_label)
        self.fake_label = float(fake_label)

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
        return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, value))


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


@dataclass(frozen=True)
class LossWeights:
    """Weights of the generator objective (see module docstring for the defaults).

    Attributes:
        gan: ``lambda1``, adversarial term (0 disables the discriminator).
        l1: ``lambda2``, L1 term.
        dice: ``lambda3``, Dice term.
        dice_smooth: smoothing of the Dice loss.
    """

    gan: float = 1.0
    l1: float = 100.0
    dice: float = 10.0
    dice_smooth: float = 1.0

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
        self.gan = GANLoss()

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
            ``"gan"``, ``"l1"``, ``"dice"``, ``"total"`` to floats (unweighted parts,
            weighted total).
        """
        w = self.weights
        l1 = l1_loss(pred, target)
        dice = dice_loss(pred, target, w.dice_smooth)
        total = w.l1 * l1 + w.dice * dice
        gan_value = 0.0
        if fake_logits is not None and w.gan != 0:
            gan = self.gan(fake_logits, True)
            total = total + w.gan * gan
            gan_value = float(gan.detach())
        parts = {
            "gan": gan_value,
            "l1": float(l1.detach()),
            "dice": float(dice.detach()),
            "total": float(total.detach()),
        }
        return total, parts
