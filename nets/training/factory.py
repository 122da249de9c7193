"""pix2pix-style factories: ``define_G`` / ``define_D`` and checkpoint rebuilding.

Generators are looked up in the plain dict :data:`nets.models.GENERATORS`
(``"lwnet"``: :class:`nets.models.LWNet`, ``"unet"``: :class:`nets.models.UNet`);
there is no import-by-name registry.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from nets.models import GENERATORS, build_generator, generator_spec
from nets.training.discriminator import PatchDiscriminator, patch_discriminator

__all__ = ["GENERATORS", "build_generator", "define_D", "define_G", "generator_spec"]


def define_G(name: str, **cfg: Any) -> nn.Module:
    """Create a generator.

    Args:
        name: ``"lwnet"`` or ``"unet"``.
        **cfg: fields of the model's config dataclass (``LWNetConfig`` /
            ``UNetConfig``); omitted fields take their defaults.

    Returns:
        The generator module (random initialisation).

    Raises:
        ValueError: unknown name or config key.
    """
    return build_generator({"model_name": name, "model_config": cfg})


def define_D(**cfg: Any) -> PatchDiscriminator:
    """Create the PatchGAN + CBAM discriminator.

    Args:
        **cfg: fields of :class:`nets.training.discriminator.PatchDiscriminatorConfig`.

    Returns:
        The discriminator module.
    """
    try:
        return patch_discriminator(**cfg)
    except TypeError as exc:
        raise ValueError(f"invalid discriminator config: {exc}") from None
