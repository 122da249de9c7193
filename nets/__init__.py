"""The guidance network: what it is and how it is fed (PyTorch, numpy, OpenCV; never OMPL).

Dependencies point training -> networks <- runtime: the run-time plugin (:mod:`lwplan_ompl`)
imports the modules below and never :mod:`nets.training`; nothing here imports
:mod:`nets.training`, :mod:`lwplan_ompl`, ``datagen`` or ``benchmarks`` (tests/test_layering.py).

Modules (import the one you need; this package imports nothing by itself):

* :mod:`nets.encoding` -- the network input encoding (numpy only).
* :mod:`nets.resize` -- a map of any size to the network grid and back (numpy + OpenCV; the
  one preprocessing path of the run-time plugin's ONNX and PyTorch backends, and datagen's).
* :mod:`nets.models` -- the generators LWNet and UNet and their registry ``GENERATORS``.
* :mod:`nets.checkpoint` -- safe checkpoints; ``load_generator`` for the runtime.
* :mod:`nets.onnx_format` -- what an exported ONNX model looks like (names, metadata).
* :mod:`nets.export` (``lwplan-export-onnx``) -- checkpoint to ONNX, checked against PyTorch.
* :mod:`nets.fileio` -- atomic file writes (standard library only; used by every package).
* :mod:`nets.entry` -- console entry points that say in one line when PyTorch is missing.
* :mod:`nets.training` -- everything only training needs (discriminator, losses, metrics, the
  dataset shard format, the training step and loop, evaluation).
"""
