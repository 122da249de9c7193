"""Training the guidance network (PyTorch + numpy; never OMPL, never imported by the runtime).

Modules (import the one you need; this package imports nothing by itself):

* :mod:`nets.training.shards` -- dataset file format: shards + manifest (numpy only), and
  :data:`nets.training.shards.FAMILIES`, the scene family names in index order.
* :mod:`nets.training.discriminator` -- the PatchGAN + CBAM discriminator.
* :mod:`nets.training.factory` -- pix2pix-style ``define_G`` / ``define_D``.
* :mod:`nets.training.losses`, :mod:`nets.training.metrics`, :mod:`nets.training.flops`.
* :mod:`nets.training.seeding` -- ``seed_torch`` (Python, numpy and PyTorch RNGs).
* :mod:`nets.training.step` -- one GAN training step (and its mixed-precision helper).
* :mod:`nets.training.train` (``lwplan-train``) and :mod:`nets.training.evaluate`
  (``lwplan-eval-net``).
* :mod:`nets.training.synthetic` -- tiny random datasets for tests and smoke runs.
"""
