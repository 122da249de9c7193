"""Running the guidance network: ONNX Runtime or PyTorch behind one small interface.

A :class:`Runner` takes the encoded input (``(1, C, H, W)`` float32, made by
:func:`nets.resize.prepare_input`, the one preprocessing path of both backends) and returns the
network's ``(1, 1, H, W)`` output as numpy. :func:`load_runner` picks and loads one (cached per
process, with one warm-up pass so that reported inference times are the steady per-query cost):

* ``backend="onnx"``: ONNX Runtime on an ``.onnx`` file (made by ``lwplan-export-onnx``; the
  shipped ``default.onnx``, or the ``.onnx`` beside a ``.pt`` checkpoint). Never imports torch.
* ``backend="torch"``: PyTorch on a ``.pt`` checkpoint, loaded with ``weights_only`` through
  :func:`nets.checkpoint.load_generator` (no training code).
* ``backend="auto"`` (default): ONNX Runtime when it is installed, the device is the CPU and an
  ``.onnx`` model is there (for a ``.pt`` checkpoint: ``X.onnx`` beside ``X.pt``, exported from
  that very file, checked by its SHA-256 in the ONNX metadata); PyTorch otherwise.

Model version: each backend reads the model's version label (e.g. ``"1.0"``) from its file,
the ONNX metadata key :data:`nets.onnx_format.META_MODEL_VERSION` or the checkpoint's
``model_version`` (:mod:`nets.checkpoint`), into :attr:`Runner.model_version`; ``""`` for an
unversioned model.

Threads: PyTorch follows ``OMP_NUM_THREADS`` by itself; the ONNX session reads the same variable
(unset = ONNX Runtime's default, one thread per physical core), so one setting governs both.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from nets import onnx_format
from nets.resize import DEFAULT_INPUT_SIZE

from .errors import LwplanError

MODELS_DIR = Path(__file__).resolve().parent / "data" / "models"
DEFAULT_MODEL = MODELS_DIR / "default.pt"
DEFAULT_ONNX = MODELS_DIR / "default.onnx"
#: Side of the square network input, cells (the size the shipped model was trained at).
INPUT_SIZE = DEFAULT_INPUT_SIZE
BACKENDS = ("auto", "onnx", "torch")


@dataclass(frozen=True)
class Runner:
    """A loaded network.

    Attributes:
        backend: "onnx" or "torch".
        path: the model file it runs.
        input_kind: "dual" or "single" (how inputs are encoded).
        run: ``(1, C, H, W)`` float32 -> ``(1, 1, H, W)`` float32 numpy.
        model_version: the model's version label from its file (e.g. ``"1.0"``); ``""`` when
            the file has none.
    """

    backend: str
    path: Path
    input_kind: str
    run: Callable[[np.ndarray], np.ndarray]
    model_version: str = ""


def _one_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return (lines[0] if lines else type(exc).__name__)[:200]


def _threads() -> int:
    try:
        return max(0, int(os.environ.get("OMP_NUM_THREADS", "0") or 0))
    except ValueError:
        return 0


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError:
        raise LwplanError(
            "backend 'onnx' needs onnxruntime, which is not installed (pip install onnxruntime)"
        ) from None
    return onnxruntime


def have_onnxruntime() -> bool:
    """True when ``import onnxruntime`` works (imports it)."""
    try:
        _onnxruntime()
    except LwplanError:
        return False
    return True


@lru_cache(maxsize=8)
def _onnx_session(path: str, device: str, threads: int):
    ort = _onnxruntime()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3  # errors only: no warnings on stderr
    providers = ["CPUExecutionProvider"]
    if device != "cpu":
        if "CUDAExecutionProvider" not in ort.get_available_providers():
            raise LwplanError(
                f"ONNX Runtime here has no {device} support (CPU only); use --device cpu "
                "or --backend torch"
            )
        providers.insert(0, "CUDAExecutionProvider")
    try:
        sess = ort.InferenceSession(path, opts, providers=providers)
    except Exception as exc:  # noqa: BLE001 - any failure means "not a loadable model"
        raise LwplanError(f"ONNX model {path}: not a valid ONNX model ({_one_line(exc)})") from None
    inputs, outputs = sess.get_inputs(), sess.get_outputs()
    names = [i.name for i in inputs]
    if names != [onnx_format.INPUT_NAME] or [o.name for o in outputs] != [onnx_format.OUTPUT_NAME]:
        raise LwplanError(
            f"ONNX model {path}: inputs {names} / outputs {[o.name for o in outputs]} are not "
            f"an lwplan guidance network's (['{onnx_format.INPUT_NAME}'] / ['{onnx_format.OUTPUT_NAME}'])"
        )
    meta = sess.get_modelmeta().custom_metadata_map
    if meta.get(onnx_format.META_KIND) != onnx_format.KIND:
        raise LwplanError(
            f"ONNX model {path}: not an lwplan guidance network (no '{onnx_format.META_KIND}' = "
            f"'{onnx_format.KIND}' metadata; export checkpoints with lwplan-export-onnx)"
        )
    input_kind = meta.get(onnx_format.META_INPUT_KIND, "dual")
    shape = inputs[0].shape
    want = onnx_format.channels_of(input_kind)
    if len(shape) != 4 or shape[1] != want:
        raise LwplanError(
            f"ONNX model {path}: input shape {shape} does not take {want} channel(s) "
            f"(batch, {want}, H, W) for its '{input_kind}' encoding"
        )
    version = meta.get(onnx_format.META_MODEL_VERSION, "")
    problem = onnx_format.model_version_problem(version) if version else None
    if problem:
        raise LwplanError(f"ONNX model {path}: metadata {onnx_format.META_MODEL_VERSION} {problem}")
    return sess, input_kind, meta.get(onnx_format.META_SOURCE_SHA256, ""), version


@lru_cache(maxsize=8)
def _onnx_runner(path: Path, device: str, threads: int) -> Runner:
    sess, input_kind, _, version = _onnx_session(str(path), device, threads)

    def run(x: np.ndarray) -> np.ndarray:
        return sess.run(None, {onnx_format.INPUT_NAME: x})[0]

    x = np.zeros((1, onnx_format.channels_of(input_kind), INPUT_SIZE, INPUT_SIZE), np.float32)
    try:
        run(x)  # warm-up (see load_torch_model); also proves the model runs on our input
    except Exception as exc:  # noqa: BLE001 - a model that cannot run on our input is not ours
        raise LwplanError(
            f"ONNX model {path}: fails on a guidance input ({_one_line(exc)})"
        ) from None
    return Runner("onnx", path, input_kind, run, version)


@lru_cache(maxsize=4)
def load_torch_model(path: str, device: str):
    """Load (once per process) a ``.pt`` checkpoint and run one warm-up pass.

    Returns:
        ``(model in eval mode, info dict)`` from :func:`nets.checkpoint.load_generator`.

    Raises:
        LwplanError: PyTorch missing, or a corrupt/mismatched checkpoint (one line).
    """
    try:
        import torch

        from nets.checkpoint import CheckpointError, load_generator
    except ImportError:
        raise LwplanError(
            "backend 'torch' needs PyTorch, which is not installed "
            "(pip install 'lwplan-ompl[torch]', or use the ONNX model: --backend onnx)"
        ) from None
    try:
        model, info = load_generator(path, device=device)
    except CheckpointError as exc:
        raise LwplanError(str(exc)) from None
    # warm-up: the first forward pass of a process pays one-off kernel set-up (seconds on a
    # busy CPU); do it here so that reported inference times are the steady per-query cost
    c = onnx_format.channels_of(getattr(model, "input_kind", "dual"))
    with torch.inference_mode():
        model(torch.zeros(1, c, INPUT_SIZE, INPUT_SIZE, device=device))
    return model, info


@lru_cache(maxsize=4)
def _torch_runner(path: Path, device: str) -> Runner:
    model, info = load_torch_model(str(path), device)
    import torch

    def run(x: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return model(torch.from_numpy(x).to(device)).float().cpu().numpy()

    version = info.get("model_version") or ""
    return Runner("torch", path, info.get("input_kind") or "dual", run, version)


@lru_cache(maxsize=16)
def _sha256(path: str, mtime_ns: int, size: int) -> str:
    return onnx_format.file_sha256(path)


def _matching_export(pt: Path, onnx_path: Path, device: str) -> bool:
    """True when ``onnx_path`` is a valid export of exactly the checkpoint ``pt``."""
    try:
        _, _, source, _ = _onnx_session(str(onnx_path), device, _threads())
    except LwplanError:
        return False
    st = pt.stat()
    return source == _sha256(str(pt), st.st_mtime_ns, st.st_size)


def resolve(checkpoint: str | Path | None, backend: str, device: str) -> tuple[str, Path]:
    """Which backend runs which file (see the module docstring).

    Args:
        checkpoint: a ``.pt`` or ``.onnx`` file; None = the shipped default model.
        backend: "auto", "onnx" or "torch".
        device: "cpu" or "cuda".

    Returns:
        ``(backend, path)`` with backend "onnx" or "torch".

    Raises:
        LwplanError: unknown backend, missing file, or a backend that cannot run the model.
    """
    if backend not in BACKENDS:
        raise LwplanError(f"unknown backend {backend!r} (choose from {', '.join(BACKENDS)})")
    if checkpoint is None:
        pt, onx, what = DEFAULT_MODEL, DEFAULT_ONNX, "the default model"
    else:
        path = Path(checkpoint)
        if not path.is_file():
            raise LwplanError(f"checkpoint {path} does not exist")
        if path.suffix.lower() == ".onnx":
            pt, onx, what = None, path, "checkpoint"
        else:
            pt, onx, what = path, path.with_suffix(".onnx"), "checkpoint"
    if backend == "torch":
        if pt is None:
            raise LwplanError(f"{onx} is an ONNX model: it runs with backend 'onnx', not 'torch'")
        if not pt.is_file():
            raise LwplanError(f"{what} {pt} does not exist")
        return "torch", pt
    if backend == "onnx":
        if not onx.is_file():
            raise LwplanError(
                f"no ONNX model {onx}: make it with lwplan-export-onnx {pt} --out {onx}"
            )
        _onnxruntime()
        return "onnx", onx
    # auto
    usable = onx.is_file() and device == "cpu" and have_onnxruntime()
    if usable and (pt is None or checkpoint is None or _matching_export(pt, onx, device)):
        return "onnx", onx
    if pt is None:
        _onnxruntime()  # an .onnx file and no onnxruntime: say so
        return "onnx", onx
    if not pt.is_file():
        raise LwplanError(f"{what} {pt} does not exist")
    return "torch", pt


def load_runner(
    checkpoint: str | Path | None = None,
    backend: str = "auto",
    device: str = "cpu",
    threads: int | None = None,
) -> Runner:
    """Resolve and load the network (cached per process; see the module docstring).

    Args:
        checkpoint, backend, device: see :func:`resolve`.
        threads: ONNX Runtime's intra-op threads (None: ``OMP_NUM_THREADS``, unset = its
            default); PyTorch's are process-wide (``torch.set_num_threads``).

    Raises:
        LwplanError: see :func:`resolve`; also a corrupt or foreign model file.
    """
    which, path = resolve(checkpoint, backend, device)
    path = path.resolve()
    if which == "onnx":
        return _onnx_runner(path, device, _threads() if threads is None else int(threads))
    return _torch_runner(path, device)
