"""What every network's configuration dataclass shares: a JSON-friendly dict and back.

The configurations are frozen dataclasses saved beside each checkpoint (``config.json`` and
the checkpoint's metadata); :class:`ModelConfig` gives them one ``to_dict`` / ``from_dict``.
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any, ClassVar


class ModelConfig:
    """Mixin of the frozen configuration dataclasses of :mod:`nets.models`.

    Attributes:
        label: the network's name in error messages ("UNet", "LWNet", ...).
    """

    label: ClassVar[str] = "model"

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (tuples become lists)."""
        d = asdict(self)  # type: ignore[call-overload]
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        """Rebuild from :meth:`to_dict` output; unknown keys raise ``ValueError``."""
        unknown = sorted(set(d) - {f.name for f in fields(cls)})  # type: ignore[arg-type]
        if unknown:
            raise ValueError(f"unknown {cls.label} config keys: {', '.join(unknown)}")
        return cls(**d)
