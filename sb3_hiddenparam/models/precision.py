"""The arithmetic the world models train in: float32, or bfloat16 mixed precision (autocast)
where the hardware computes it natively."""

from __future__ import annotations

import contextlib
import functools
from typing import Any

import torch as th

from sb3_hiddenparam.common import check_choice

#: What ``precision`` may be: ``"float32"`` (every operation in float32), ``"bfloat16"``
#: (the decoder's training passes under ``torch.autocast``: its matrix products in bfloat16,
#: accumulated, kept and stepped in float32) or ``"auto"`` (bfloat16 on a CPU that computes it
#: natively, else float32).
PRECISIONS = ("float32", "bfloat16", "auto")


@functools.cache  # the machine's instructions: asked once, not at every training step
def native_bfloat16(device: th.device) -> bool:
    """
    Whether ``"auto"`` takes bfloat16 on ``device``: a CPU that multiplies bfloat16 matrices
    natively (AVX512-BF16 or AMX instructions; elsewhere autocast emulates it, slower than
    float32). A CUDA device is not chosen automatically: these small models gain little there,
    and bfloat16 in cuDNN's GRU has not been checked on one; ``"bfloat16"`` asks for it.

    :param device: the device
    :return: whether ``"auto"`` resolves to bfloat16 there
    """
    if device.type != "cpu":
        return False
    # torch's own checks (private; a torch without them is taken to have neither)
    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(th.cpu, name, lambda: False)()) for name in checks)


def check_precision(precision: Any) -> str:
    """
    :param precision: ``"float32"``, ``"bfloat16"`` or ``"auto"``
    :return: the precision
    :raises ValueError: for anything else
    """
    return check_choice(precision, "precision", PRECISIONS)


def resolve_precision(precision: str, device: th.device) -> str:
    """
    The precision a model set to ``precision`` trains in on ``device``.

    :param precision: ``"float32"``, ``"bfloat16"`` or ``"auto"``
    :param device: the model's device
    :return: ``"float32"`` or ``"bfloat16"``
    """
    if check_precision(precision) == "auto":
        return "bfloat16" if native_bfloat16(device) else "float32"
    return precision


def training_autocast(precision: str, device: th.device) -> contextlib.AbstractContextManager:
    """
    The context the training forward passes run in: ``torch.autocast`` to bfloat16 when
    ``precision`` resolves to it, else nothing. Validation losses, inference and the weights
    stay float32.

    :param precision: the model's ``precision``
    :param device: the model's device
    :return: the context manager
    """
    if resolve_precision(precision, device) == "bfloat16":
        # no cast cache: with it, fits side by side in threads (the pipeline's fit_concurrently)
        # gave other results than each fit alone
        return th.autocast(device_type=device.type, dtype=th.bfloat16, cache_enabled=False)
    return contextlib.nullcontext()
