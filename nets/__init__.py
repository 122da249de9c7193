"""Neural guidance-map generation for lwplan-ompl (pure PyTorch + numpy, never OMPL).

Modules (import the one you need; this package imports nothing by itself):

* :mod:`nets.encoding` -- the network input encoding (numpy only; used at run time).
* :mod:`nets.shards` -- dataset file format: shards + manifest (numpy only).
* :mod:`nets.models` / :mod:`nets.factory` -- LWNet, UNet, PatchGAN+CBAM; ``define_G``.
* :mod:`nets.checkpoint` -- safe checkpoints; ``load_generator`` for the runtime.
* :mod:`nets.losses`, :mod:`nets.metrics`, :mod:`nets.flops`, :mod:`nets.seeding`.
* :mod:`nets.train` (``lwplan-train``) and :mod:`nets.evaluate` (``lwplan-eval-net``).
* :mod:`nets.synthetic` -- tiny random datasets for tests and smoke runs.
"""
