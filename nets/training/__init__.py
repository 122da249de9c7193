"""Training the guidance network (PyTorch + numpy; never OMPL, never imported by the runtime).

Modules (import the one you need; this package imports nothing by itself):

* :mod:`nets.training.shards` -- dataset file format: shards + manifest (numpy only), and
  :data:`nets.training.shards.FAMILIES`, the scene family names in index order.
* :mod:`nets.training.discriminator` -- the PatchGAN + CBAM discriminator.
* :mod:`nets.training.factory` -- pix2pix-style ``define_G`` / ``define_D``.
* :mod:`nets.training.losses`, :mod:`nets.training.metrics`, :mod:`nets.training.flops`.
* :mod:`nets.training.seeding` -- ``seed_torch`` (Python, numpy and PyTorch RNGs).
* :mod:`nets.training.step` -- one GAN training step: ``discriminator_step`` then
  ``generator_step`` (and the mixed-precision helper).
* :mod:`nets.training.config` -- ``TrainConfig``, a run's options (the CLI's defaults' home).
* :mod:`nets.training.setup` -- ``prepare``: check a config, build a ``TrainingSetup``.
* :mod:`nets.training.loop` -- ``train(TrainConfig(...))``, the epoch loop and resuming.
* :mod:`nets.training.runlog` -- ``log.csv`` and ``curves.png``.
* :mod:`nets.training.train` (``lwplan-train``: parser and ``main``) and
  :mod:`nets.training.evaluate` (``lwplan-eval-net``).
* :mod:`nets.training.synthetic` -- tiny random datasets for tests and smoke runs.
"""
