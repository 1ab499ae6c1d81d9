"""Where a run's tensors live (the top-level ``device`` setting), and the crossings between them and numpy.

Every stage forms its losses in torch on the problem's device; what only runs on the CPU (the
Embree BVH, ipctk's barrier and CCD, the Poisson factorization) takes its inputs through
:func:`to_numpy` and hands its outputs back with :func:`on_device`. ``auto`` picks CUDA when
torch sees a GPU and falls back to the CPU otherwise; an explicit ``cuda`` without one is an error.
torch is imported only when a device is resolved or a tensor crosses (a cached run never does).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeAlias

from meshon.core.errors import require

if TYPE_CHECKING:
    import numpy as np
    import torch

DEVICE_NAMES = ("auto", "cpu", "cuda")  # or cuda:<n>
CPU = "cpu"
Device: TypeAlias = "torch.device | str"  # what torch's ``device=`` takes (a problem carries the resolved name)


def check_device_name(name: str, key: str = "device") -> None:
    """``name`` is one of auto, cpu, cuda, cuda:<n> (``key``: the setting, for the message)."""
    require(name in DEVICE_NAMES or (name.startswith("cuda:") and name[5:].isdigit()),
            f"{key} must be auto, cpu, cuda or cuda:<n>, got {name!r}")


class DeviceUnavailable(RuntimeError):
    """A CUDA device was asked for and torch sees none (or not that one)."""


def resolve_device(name: str, key: str = "device") -> torch.device:
    """The torch device of a setting: ``auto`` -> CUDA when torch sees a GPU, else the CPU."""
    import torch

    check_device_name(name, key)
    if name == "auto":
        return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise DeviceUnavailable(f"{key}={name}, but torch sees no CUDA device here (use auto or cpu)")
        if (device.index or 0) >= torch.cuda.device_count():
            raise DeviceUnavailable(f"{key}={name}, but torch sees {torch.cuda.device_count()} CUDA device(s)")
    return device


def set_torch_threads(threads: int) -> None:
    """torch's intra-op CPU threads in this process (0: torch's default, one per core).

    The stages' tensors are small (10^3-10^5 elements) and run between FCPW's, Embree's and ipctk's
    own parallel queries, so torch's spinning OpenMP threads mostly contend with those for the cores:
    one thread was measured 0.8x the time of Init-Step 3 on two cores (docs/benchmarks/README.md)."""
    import torch

    require(threads >= 0, f"torch_threads must be >= 0, got {threads}")
    if threads > 0 and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def set_blas_threads(threads: int) -> None:
    """The threads of numpy's and scipy's BLAS (OpenBLAS) in this process (0: left as they are).

    Their calls here are small (L-BFGS dot products, SuperLU's kernels, 3 x 3 fits), and their threads spin
    after each call, contending with ipctk's, Embree's and FCPW's for the cores: with one thread the Step-4
    benchmark took 61.1 s against 70.3-71.7 s on 2 cores (one run; docs/benchmarks/README.md). A threaded BLAS
    splits its sums by the thread count, so one thread also makes the results independent of the core count."""
    from threadpoolctl import threadpool_limits

    require(threads >= 0, f"blas_threads must be >= 0, got {threads}")
    if threads > 0:
        threadpool_limits(limits=threads, user_api="blas")  # process-wide until changed (not a context here)


def describe(name: str, device: torch.device) -> str:
    """For the log: which device runs the tensors, and why when ``auto`` fell back to the CPU."""
    if name == "auto" and device.type == "cpu":
        return "cpu (device=auto: torch sees no CUDA device)"
    return str(device)


def to_numpy(t: torch.Tensor) -> np.ndarray:
    """A detached host copy (a view on the CPU) of a tensor on any device."""
    return t.detach().cpu().numpy()


def on_device(array: np.ndarray, like: torch.Tensor) -> torch.Tensor:
    """``array`` as a tensor on ``like``'s device, in ``like``'s dtype when floating (integers stay integers)."""
    import numpy as np
    import torch

    a = np.asarray(array)
    dtype = like.dtype if np.issubdtype(a.dtype, np.floating) else None
    return torch.as_tensor(a, dtype=dtype, device=like.device)
