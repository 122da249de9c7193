"""Neural guidance-map generation for lwplan-ompl (pure PyTorch + numpy, never OMPL).

Modules (import the one you need; this package imports nothing by itself):

* :mod:`nets.encoding` -- the network input encoding (numpy only; used at run time).
* :mod:`nets.resize` -- a map of any size to the network grid and back (numpy + OpenCV; the
  one preprocessing path of the run-time plugin's ONNX and PyTorch backends, and datagen's).
* :mod:`nets.onnx_format` -- what an exported ONNX model looks like (names, metadata).
* :mod:`nets.export` (``lwplan-export-onnx``) -- checkpoint to ONNX, checked against PyTorch.
* :mod:`nets.entry` -- console entry points that say in one line when PyTorch is missing.
* :mod:`nets.shards` -- dataset file format: shards + manifest (numpy only).
* :mod:`nets.models` / :mod:`nets.factory` -- LWNet, UNet, PatchGAN+CBAM; ``define_G``.
* :mod:`nets.checkpoint` -- safe checkpoints; ``load_generator`` for the runtime.
* :mod:`nets.losses`, :mod:`nets.metrics`, :mod:`nets.flops`, :mod:`nets.seeding`.
* :mod:`nets.train` (``lwplan-train``) and :mod:`nets.evaluate` (``lwplan-eval-net``).
* :mod:`nets.synthetic` -- tiny random datasets for tests and smoke runs.
"""
