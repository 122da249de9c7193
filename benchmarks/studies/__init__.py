"""Design and speed studies: one question each, answered by a committed result file.

Not part of the installed package (``pyproject.toml`` leaves this folder out): run them from a
checkout, ``python -m benchmarks.studies.NAME --help``. ``README.md`` here lists each study's
question, command, result file and conclusion. The product's benchmark harness and its
standing speed benchmarks stay in :mod:`benchmarks`.
"""
