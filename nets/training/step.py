"""One training step of ``lwplan-train`` and the precision it runs in.

:func:`train_step` is the pix2pix step -- :func:`discriminator_step`, then
:func:`generator_step`, kept apart as pix2pix keeps ``backward_D`` and ``backward_G`` -- with the
cGAN remedies of :class:`DiscriminatorSchedule`; :class:`Amp` and :func:`resolve_precision`
choose float32 or bfloat16 autocast for the forward passes (CPUs with AVX512-BF16 or
AMX-BF16, CUDA devices with bf16). ``benchmarks/studies/train_speed.py`` times this very step.
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from nets.models import to_model_input
from nets.training.losses import GANLoss, GeneratorObjective

__all__ = [
    "Amp",
    "DiscriminatorSchedule",
    "autocast",
    "bf16_supported",
    "cpu_has_bf16",
    "discriminator_step",
    "generator_step",
    "resolve_precision",
    "train_step",
]

#: What ``--precision auto`` picks, by device type where bf16 is supported. CPU: bf16, since
#: bf16 autocast never took more CPU time per step than fp32 on this project's AMX-BF16
#: Xeon and up to 19 % less (three interleaved runs of ``benchmarks/studies/train_speed.py``:
#: 1.00-1.19x without the GAN term, 1.03-1.15x with it; the committed one 1.00x / 1.03x;
#: the lightweight net's convolutions are small, batch norm and ReLU memory-bound), with the
#: same losses after a short run. CUDA: fp32 until measured there
#: (``python benchmarks/studies/train_speed.py --device cuda``).
AUTO_PRECISION: dict[str, str] = {"cpu": "bf16", "cuda": "fp32"}


def cpu_has_bf16() -> bool:
    """True when this CPU has bfloat16 arithmetic (``avx512_bf16`` or ``amx_bf16`` in
    ``/proc/cpuinfo``'s flags); False where that cannot be read."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[1].split())
            return bool(flags & {"avx512_bf16", "amx_bf16"})
    return False


def bf16_supported(device: torch.device) -> bool:
    """Whether ``device`` runs bfloat16 autocast at hardware speed."""
    if device.type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if device.type == "cpu":
        return cpu_has_bf16()
    return False


def resolve_precision(name: str, device: torch.device, prog: str = "lwplan-train") -> str:
    """``--precision`` -> "fp32" or "bf16" for ``device``; an explicit bf16 request on
    hardware without bf16 falls back to fp32 with one warning on stderr (``prog``: the
    program named in it)."""
    if name == "fp32":
        return "fp32"
    ok = bf16_supported(device)
    if name == "bf16":
        if not ok:
            print(
                f"{prog}: warning: --precision bf16: this {device.type.upper()} has no bfloat16 "
                "support; training in fp32",
                file=sys.stderr,
            )
        return "bf16" if ok else "fp32"
    return AUTO_PRECISION.get(device.type, "fp32") if ok else "fp32"


def autocast(device: torch.device, precision: str) -> contextlib.AbstractContextManager:
    """The autocast context for the forward passes (a no-op for fp32)."""
    if precision == "bf16":
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def _set_requires_grad(module: nn.Module, flag: bool) -> None:
    for p in module.parameters():
        p.requires_grad_(flag)


@dataclass(frozen=True)
class Amp:
    """Where and in which precision the forward passes run (``precision``: "fp32"/"bf16")."""

    device: torch.device
    precision: str = "fp32"

    def __call__(self) -> contextlib.AbstractContextManager:
        """A fresh autocast context (a no-op for fp32)."""
        return autocast(self.device, self.precision)


@dataclass(frozen=True)
class DiscriminatorSchedule:
    """How the discriminator is trained in a step (remedies for an unstable cGAN).

    Attributes:
        update: whether D takes its optimiser step on this batch (``--d-every``).
        noise: standard deviation of the instance noise added to the guidance channel of
            both pairs D sees (``--instance-noise``, already decayed for this epoch).
    """

    update: bool = True
    noise: float = 0.0


def _noisy(pair: torch.Tensor, sigma: float) -> torch.Tensor:
    """``pair`` with Gaussian noise on its last channel (the guidance map)."""
    if sigma <= 0:
        return pair
    noise = torch.zeros_like(pair)
    noise[:, -1:] = torch.randn_like(pair[:, -1:]) * sigma
    return pair + noise


def discriminator_step(
    D: nn.Module,
    opt_d: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    fake: torch.Tensor,
    gan_loss: GANLoss,
    *,
    amp: Amp,
    noise: float = 0.0,
) -> float:
    """The discriminator's step (pix2pix's ``backward_D``): real pairs against generated ones.

    D learns to tell the real pair ``(x, y)`` from the generated pair ``(x, fake)``; ``fake``
    is detached, so no gradient reaches the generator. The loss is the mean of the two
    halves, ``0.5 * (gan_loss(D(x, y), real) + gan_loss(D(x, fake), fake))``.

    Args:
        D: the discriminator; opt_d: its optimiser (takes one step).
        x: (B, C, H, W) inputs; y: (B, 1, H, W) targets; fake: (B, 1, H, W) generator output
            (float32).
        gan_loss: the adversarial loss.
        amp: precision of the forward passes.
        noise: standard deviation of the instance noise on the guidance channel of both pairs.

    Returns:
        The discriminator loss.
    """
    _set_requires_grad(D, True)
    opt_d.zero_grad(set_to_none=True)
    with amp():
        d_real = D(_noisy(torch.cat([x, y], dim=1), noise))
        d_fake = D(_noisy(torch.cat([x, fake.detach()], dim=1), noise))
    ld = 0.5 * (gan_loss(d_real.float(), True) + gan_loss(d_fake.float(), False))
    ld.backward()
    opt_d.step()
    return float(ld.detach())


def generator_step(
    D: nn.Module | None,
    opt_g: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    fake: torch.Tensor,
    objective: GeneratorObjective,
    *,
    amp: Amp,
    noise: float = 0.0,
) -> dict[str, float]:
    """The generator's step (pix2pix's ``backward_G``): minimise the generator objective.

    With D frozen, the adversarial term comes from D's verdict on ``(x, fake)``; the gradient
    flows through ``fake`` back into the generator that produced it.

    Args:
        D: the discriminator, or None to train without the adversarial term.
        opt_g: the generator's optimiser (takes one step).
        x: (B, C, H, W) inputs; y: (B, 1, H, W) targets; fake: (B, 1, H, W) generator output
            (float32, not detached).
        objective: :class:`nets.training.losses.GeneratorObjective`.
        amp: precision of D's forward pass.
        noise: instance noise on the guidance channel of the pair D judges.

    Returns:
        The objective's parts (``total``, ``gan``, ``l1``, ``dice``, ``cldice``).
    """
    fake_logits = None
    if D is not None:
        _set_requires_grad(D, False)  # fool the frozen discriminator
        with amp():
            fake_logits = D(_noisy(torch.cat([x, fake], dim=1), noise))
        fake_logits = fake_logits.float()
    opt_g.zero_grad(set_to_none=True)
    total, parts = objective(fake, y, fake_logits)
    total.backward()
    opt_g.step()
    return parts


def train_step(
    G: nn.Module,
    D: nn.Module,
    opt_g: torch.optim.Optimizer,
    opt_d: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    objective: GeneratorObjective,
    gan_loss: GANLoss,
    *,
    use_d: bool,
    amp: Amp,
    schedule: DiscriminatorSchedule | None = None,
) -> tuple[float, dict[str, float]]:
    """One pix2pix step on a batch: the generator's forward pass, then
    :func:`discriminator_step`, then :func:`generator_step`.

    The forward passes run under ``amp`` (bf16 autocast or none); network outputs are cast
    to float32 before every loss, so the losses, gradients of the loss and optimiser state
    stay float32.

    Args:
        G, D: generator and discriminator (on ``x``'s device).
        opt_g, opt_d: their optimisers.
        x: (B, C, H, W) inputs; y: (B, 1, H, W) targets.
        objective: the generator objective; gan_loss: the discriminator's loss.
        use_d: run the discriminator (False when the GAN weight is 0).
        amp: precision of the forward passes.
        schedule: whether D updates on this batch and its instance noise (default: update,
            no noise). Without an update D still judges the generated pair for G's loss.

    Returns:
        ``(loss_d, parts)``: the discriminator loss (0 without D or without an update) and
        the objective's parts.
    """
    with amp():
        fake = G(to_model_input(x, G.input_kind))
    fake = fake.float()
    sched = schedule or DiscriminatorSchedule()
    loss_d = 0.0
    if use_d and sched.update:
        loss_d = discriminator_step(D, opt_d, x, y, fake, gan_loss, amp=amp, noise=sched.noise)
    parts = generator_step(
        D if use_d else None, opt_g, x, y, fake, objective, amp=amp, noise=sched.noise
    )
    return loss_d, parts
