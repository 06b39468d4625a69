"""One set of numpy kernels on every CPU: the pin behind "same scenario and seed, same digest".

numpy chooses SIMD kernels when it is imported, from the CPU's features (its *dispatch targets*,
``X86_V3``/AVX2, ``X86_V4``/AVX-512 and so on), and those kernels are not bit-equal to each other:
on AVX-512, ``arctan2``, ``exp``, ``log1p``, ``power`` … differ from the AVX2 ones in the last bit
for a few percent of inputs, and float64 ``tanh`` differs between AVX2 and the baseline. The
baseline kernels are the ones numpy's wheel was compiled for: the same machine code on every CPU
of the architecture, so the same bits.

Every process of a run therefore imports numpy with its dispatch turned off
(``NPY_ENABLE_CPU_FEATURES`` set to a blank: enable no target beyond the baseline). :func:`pin`
puts that into ``os.environ``; each of the project's packages calls it first thing, so it reaches
numpy in any process that imports the project before numpy (the ``swarm`` CLI, ``python -m
beaconswarm.launcher``, the pytest plugin, a script that imports the project first) and every
process such a process starts (the forkserver and its children, routers, host workers). An
interpreter that had imported numpy before the project keeps its kernels:
:func:`require_pinned` refuses to compute a run in it rather than record another digest.

``BEACONSWARM_NUMPY_KERNELS=native`` turns the pin off (for benchmarks of what it costs); the
recording's ``version.numpy.kernels`` metadata then says which kernels ran, and ``swarm verify``
prints it where it differs.
"""

from __future__ import annotations

import os
import sys

#: The variable that turns the pin off (value ``native``); anything else, or unset, pins.
OPT_OUT = "BEACONSWARM_NUMPY_KERNELS"
#: numpy's variable that enables only the dispatch targets it lists (baseline is always on).
ENABLE = "NPY_ENABLE_CPU_FEATURES"
#: numpy's other variable, which must not be set beside :data:`ENABLE` (numpy refuses both).
DISABLE = "NPY_DISABLE_CPU_FEATURES"
#: A blank list: no dispatch target; an empty string would mean "unset" to numpy.
NONE = " "


class KernelsNotPinned(RuntimeError):
    """numpy was imported in this interpreter before the project, with dispatched kernels active."""


def wanted() -> bool:
    """Whether this environment asks for the pin (the default) rather than numpy's own choice."""
    return os.environ.get(OPT_OUT, "").strip().lower() != "native"


def pin(environ: dict[str, str] | None = None) -> None:
    """Ask numpy for its baseline kernels only, in ``environ`` (default ``os.environ``): for this
    process if numpy is not imported yet, and for every process it starts from now on."""
    env = os.environ if environ is None else environ
    if env.get(OPT_OUT, "").strip().lower() == "native":
        return
    env.pop(DISABLE, None)
    env[ENABLE] = NONE


def _features() -> tuple[list[str], list[str], dict[str, bool]]:
    """numpy's (baseline, dispatch targets, feature -> enabled); imports numpy."""
    try:
        from numpy._core import _multiarray_umath as um  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import _multiarray_umath as um
    return list(um.__cpu_baseline__), list(um.__cpu_dispatch__), dict(um.__cpu_features__)


def active() -> list[str]:
    """The dispatch targets numpy runs in this interpreter (empty when pinned), in numpy's order."""
    _, dispatch, features = _features()
    return [t for t in dispatch if features.get(t)]


def kernels(children: bool = False) -> str:
    """numpy's kernels, as recorded: ``baseline X86_V2`` when pinned, else ``native X86_V2+X86_V3``
    (the baseline and the active targets). This interpreter's, or with ``children`` those of a
    process started now (pinned by the environment even where this interpreter is not)."""
    baseline, _, _ = _features()
    on = [] if children and wanted() else active()
    return f"native {'+'.join(baseline + on)}" if on else f"baseline {'+'.join(baseline)}"


def require_pinned(what: str = "this run") -> None:
    """Raise :class:`KernelsNotPinned` if ``what`` would compute with dispatched kernels although
    the pin is wanted (numpy was imported before the project in this interpreter)."""
    if not wanted() or "numpy" not in sys.modules:
        return
    on = active()
    if on:
        raise KernelsNotPinned(
            f"{what}: numpy was imported before beaconswarm, with its {' '.join(on)} kernels active, which give "
            f"other bits than the baseline kernels every run computes with (another digest on another CPU). "
            f"Import beaconswarm before numpy, or start Python with {ENABLE}=' ' "
            f"({OPT_OUT}=native accepts these kernels and records them).")
