"""Type stubs of the auvnav extension module (bindings/python/src).

Kept in step with the module by tests/test_stubs.py, which compares every
signature here with the compiled module's.
"""

import os
from typing import Any, Literal, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
FILTERS: tuple[str, ...]
STREAMS: tuple[str, ...]
DEFAULTS: dict[str, Any]

_Path = Union[str, "os.PathLike[str]"]
_Columns = dict[str, npt.NDArray[Any]]
_Row = Union[Sequence[float], npt.NDArray[np.float64]]
_Stream = Literal["imu", "compass", "dvl", "gps", "gps_fix", "depth"]
_Outcome = Literal["accepted", "late_applied", "late_dropped", "nonfinite"]

def simulate(
    scenario: str,
    case: int,
    out: _Path,
    seed: Optional[int] = None,
    noise_free: bool = False,
) -> dict[str, Any]:
    """Simulate a mission and write its mission log folder ``out`` (``auvnav simulate``)."""

def read_log(log_dir: _Path) -> dict[str, _Columns]:
    """Each stream of a mission log folder as a dict of numpy arrays by column."""

def run(
    log_dir: _Path,
    filter: str,
    *,
    particles: Optional[int] = None,
    resampling: Optional[str] = None,
    backend: str = "auto",
    gps: Optional[str] = None,
    init: str = "sensors",
    seed: int = 1,
    config: Optional[_Path] = None,
    rate: float = 10.0,
    out: Optional[_Path] = None,
) -> _Columns:
    """Replay a log through a filter (``auvnav run``); estimate.csv's columns as arrays."""

def score(log_dir: _Path, estimate: Union[_Path, Mapping[str, Any]]) -> dict[str, Any]:
    """The summary metrics of an estimate against the log's truth (``auvnav score``)."""

class Navigator:
    """A navigation filter fed sample by sample, as a vehicle host feeds it."""

    def __init__(
        self,
        filter: str,
        mission_toml: str,
        initial_state: Mapping[str, Any],
        config: Optional[_Path] = None,
        *,
        particles: Optional[int] = None,
        resampling: Optional[str] = None,
        backend: str = "auto",
        gps: Optional[str] = None,
        seed: int = 1,
    ) -> None: ...
    @staticmethod
    def from_log(
        log_dir: _Path,
        filter: str,
        *,
        particles: Optional[int] = None,
        resampling: Optional[str] = None,
        backend: str = "auto",
        gps: Optional[str] = None,
        init: str = "sensors",
        seed: int = 1,
        config: Optional[_Path] = None,
    ) -> "Navigator":
        """The navigator ``auvnav run`` replays ``log_dir`` through, before its first sample."""
    def push(self, stream: _Stream, row: _Row) -> _Outcome:
        """Push one sample: one CSV row of ``stream`` in column order, t first."""
    def flush(self) -> None:
        """Process everything buffered (end of stream)."""
    def estimate(self) -> dict[str, Any]:
        """The estimate at the filter's time (estimate.csv's columns, covariances, ess)."""
    def stats(self) -> dict[str, Any]:
        """The navigator's and the filter's counters."""
    def snapshot(self) -> str:
        """The whole state as JSON text."""
    @staticmethod
    def restore(text: str) -> "Navigator":
        """A navigator from ``snapshot()``'s text."""
    @property
    def time(self) -> float:
        """The filter's time (s since mission start)."""
    @property
    def filter(self) -> str:
        """The filter's name."""
    @property
    def backend(self) -> str:
        """Where the filter runs: "cpu" or "gpu"."""
    @property
    def buffered(self) -> int:
        """Samples waiting in the buffer."""
