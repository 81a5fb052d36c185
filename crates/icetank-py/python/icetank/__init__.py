"""icetank: a numerical ice tank (bonded-sphere DEM of model ice against towed structures).

The Python interface drives the same library as the ``icetank`` command line, in this process:

>>> import icetank
>>> case = icetank.load_case("cases/cssrc/202.toml", preset="smoke", set={"ice.thickness": 0.04})
>>> run = case.run()                      # the GIL is released; Ctrl-C checkpoints and raises
>>> run.loads["fx_n"]                     # numpy array, N
>>> run.stats(window=(0.5, 2.0))["ice_load_n"]["mean"]

Units are SI everywhere (m, s, kg, N, N·m, Pa), as in the case files and the outputs.
Bad input raises :class:`CaseError` (a ``ValueError``) whose message names the key path and
what would be valid; a run the engine had to stop raises :class:`RunError`.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import CaseError, RunError

__all__ = [
    "Case",
    "CaseError",
    "Run",
    "RunError",
    "Table",
    "bench",
    "calibrate",
    "lindqvist",
    "load_case",
    "open_run",
    "repeat",
    "sweep",
    "version",
]

PathLike = Union[str, "os.PathLike[str]"]
Value = Union[bool, int, float, str, Sequence[Any]]

__version__: str = _native.version().splitlines()[0]


def version() -> str:
    """The version, the commit, the backends and the CPU kernels of this build (and the one in use)."""
    return _native.version()


# --- turning Python arguments into the command line's words --------------------------------


def _toml(v: Any, key: str) -> str:
    """A Python value as the TOML literal ``--set key=value`` takes."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise CaseError(f"{key} = {f}: give a finite number")
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(x, key) for x in v) + "]"
    raise CaseError(f"{key} = {v!r}: give a number, a bool, a string or a list of them")


def _sets(set: Optional[Mapping[str, Any]]) -> List[str]:
    if set is None:
        return []
    if not isinstance(set, Mapping):
        raise CaseError(f"set = {set!r}: give a dict of case keys, e.g. {{'ice.thickness': 0.04}}")
    return [f"{k}={_toml(v, k)}" for k, v in set.items()]


def _flags(**kw: Any) -> List[str]:
    """Keyword arguments as flags: ``flexural_strength=5e5`` → ``--flexural-strength=500000.0``;
    True is a bare flag, None and False are left out, a list is written ``3,4,5``."""
    words: List[str] = []
    for k, v in kw.items():
        if v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        # --flag=value, so that a negative number is read as the value it is.
        if v is True:
            words.append(flag)
        elif isinstance(v, (list, tuple)):
            words.append(f"{flag}={','.join(str(x) for x in v)}")
        elif isinstance(v, float):
            words.append(f"{flag}={v!r}")
        else:
            words.append(f"{flag}={v}")
    return words


def _command(words: Sequence[Any], threads: Optional[int] = None) -> Tuple[Optional[Any], Optional[Path]]:
    text, directory = _native.command([str(w) for w in words], threads)
    return (json.loads(text) if text is not None else None), (Path(directory) if directory else None)


# --- cases ---------------------------------------------------------------------------------


class Case:
    """A case file with its preset and overrides, checked on loading (see :func:`load_case`)."""

    def __init__(self, path: PathLike, preset: Optional[str] = None, set: Optional[Mapping[str, Any]] = None):
        self.path: Path = Path(path)
        self.preset: Optional[str] = preset
        self.sets: List[str] = _sets(set)
        self.name, self._toml = _native.load_case(str(self.path), preset, self.sets)

    def __repr__(self) -> str:
        return f"Case({str(self.path)!r}, preset={self.preset!r}, sets={self.sets!r})"

    def _words(self, extra_sets: Sequence[str] = ()) -> List[str]:
        words = [str(self.path)]
        if self.preset is not None:
            words += ["--preset", self.preset]
        for s in [*self.sets, *extra_sets]:
            words += ["--set", s]
        return words

    def with_set(self, set: Mapping[str, Any]) -> "Case":
        """This case with more overrides (later ones win)."""
        c = Case.__new__(Case)
        c.path, c.preset, c.sets = self.path, self.preset, [*self.sets, *_sets(set)]
        c.name, c._toml = _native.load_case(str(c.path), c.preset, c.sets)
        return c

    def to_toml(self) -> str:
        """The case as it will run: the file with ``extends``, the preset and the overrides merged."""
        return self._toml

    def check(self) -> Dict[str, Any]:
        """Builds the case and times a few steps, as ``icetank check --json``: elements, bonds,
        time step, steps, window, memory, the estimated run time (s) and any warnings."""
        v, _ = _command(["check", *self._words(), "--json"])
        assert isinstance(v, dict)
        return v

    def run(
        self,
        out: Optional[PathLike] = None,
        threads: Optional[int] = None,
        backend: Optional[str] = None,
        progress: bool = True,
        checkpoint_every: Optional[str] = None,
        profile: Optional[str] = None,
    ) -> "Run":
        """Runs the case into ``out`` (default ``runs/<case name>[-<preset>]`` below the working
        directory) and returns the finished :class:`Run`.

        The GIL is released while the engine works; the progress bar goes to the terminal
        (stderr). Ctrl-C writes a checkpoint and the outputs so far, then raises
        ``KeyboardInterrupt``; ``open_run(out).resume()`` or ``icetank run --resume OUT`` goes on
        bit-identically. ``threads`` changes the speed, never the result. ``backend`` is ``"cpu"``
        (the default) or ``"gpu"`` (a Vulkan adapter with 64-bit float shaders; docs/gpu.md).
        ``checkpoint_every`` is simulated seconds (``"0.5"``) or wall clock (``"30s"``,
        ``"10min"``). ``profile`` (``"host"`` or ``"kernels"``) measures where the wall time
        goes, into :attr:`Run.profile` (docs/gpu.md); it changes no result.
        """
        words = ["run", *self._words()]
        words += _flags(
            out=out,
            threads=threads,
            backend=backend,
            checkpoint_every=checkpoint_every,
            quiet=not progress,
            profile=profile,
        )
        _, directory = _command(words, threads)
        assert directory is not None
        return Run(directory)


def load_case(path: PathLike, preset: Optional[str] = None, set: Optional[Mapping[str, Any]] = None) -> Case:
    """Reads a case file, applies a preset (``smoke``, ``quick``, ``paper`` or any the case
    defines) and overrides (``set={"ice.thickness": 0.04, "structure.speed": 0.1}``), and checks
    every value. Raises :class:`CaseError` naming the key path and the valid range."""
    return Case(path, preset, set)


# --- runs ----------------------------------------------------------------------------------


def _arrays(columns: Mapping[str, list]) -> Dict[str, np.ndarray]:
    out: Dict[str, np.ndarray] = {}
    for name, values in columns.items():
        if values and isinstance(values[0], str):
            out[name] = np.asarray(values, dtype=object)
        elif values and isinstance(values[0], int):
            out[name] = np.asarray(values, dtype=np.int64)
        else:
            out[name] = np.asarray(values, dtype=np.float64)
    return out


def _frame(columns: Mapping[str, np.ndarray]) -> Any:
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("a DataFrame needs pandas: pip install pandas") from e
    return pd.DataFrame(dict(columns))


class Table(Dict[str, np.ndarray]):
    """Columns by name (numpy arrays), as in the CSV file the command wrote, with the directory
    of the runs (``.dir``). ``.frame()`` gives a pandas DataFrame."""

    def __init__(self, columns: Mapping[str, np.ndarray], directory: Path):
        super().__init__(columns)
        self.dir: Path = directory

    def frame(self) -> Any:
        """The table as a pandas DataFrame (needs pandas)."""
        return _frame(self)


class Run:
    """A run directory (see :func:`open_run`): the case as run, loads, energy, bond failures,
    frames and the summary. Arrays are read on first use and kept."""

    def __init__(self, directory: PathLike):
        self.dir: Path = Path(directory)
        if not self.dir.is_dir():
            raise CaseError(f"{self.dir}: no such run directory")
        if not (self.dir / "case.toml").exists() and not (self.dir / "loads.csv").exists():
            raise CaseError(f"{self.dir}: neither case.toml nor loads.csv here: is this a run directory?")
        self._cache: Dict[str, Dict[str, np.ndarray]] = {}

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r}, status={self.status!r})"

    @property
    def status(self) -> str:
        """``finished``, ``running`` (or stopped: it has a checkpoint), or ``failed: …``."""
        p = self.dir / "status"
        return p.read_text().strip() if p.exists() else "unknown"

    @property
    def finished(self) -> bool:
        return self.status.startswith("finished") and (self.dir / "summary.json").exists()

    @property
    def summary(self) -> Dict[str, Any]:
        """summary.json as a dict (finished runs): the case, resolution, window, the ice load's
        statistics (N), bonds, energy budget, wall time and throughput."""
        p = self.dir / "summary.json"
        if not p.exists():
            raise RunError(f"{self.dir}: no summary.json: the run has not finished (status: {self.status})")
        with open(p) as f:
            return json.load(f)

    @property
    def profile(self) -> Dict[str, Any]:
        """profile.json as a dict (a run made with ``profile=``): the steps and wall time (s)
        of the time loop, the stepper's profile (on the GPU each kernel's seconds and
        dispatches, and the host's parts), the CPU engine's phases, and the time outside the
        stepper."""
        p = self.dir / "profile.json"
        if not p.exists():
            raise RunError(f"{self.dir}: no profile.json: the run was not profiled (run(profile='host'))")
        with open(p) as f:
            return json.load(f)

    def _csv(self, name: str) -> Dict[str, np.ndarray]:
        if name not in self._cache:
            p = self.dir / name
            if not p.exists():
                raise RunError(f"{p}: not written (status: {self.status})")
            self._cache[name] = _arrays(_native.read_csv(str(p)))
        return self._cache[name]

    @property
    def loads(self) -> Dict[str, np.ndarray]:
        """loads.csv by column: ``time_s`` (tow time, s), ``fx_n`` … ``fz_n`` (N), ``mx_nm`` …
        ``mz_nm`` (N·m), ``contacts``, ``broken_bonds``. The ice resistance is ``-loads["fx_n"]``."""
        return self._csv("loads.csv")

    def loads_frame(self) -> Any:
        """loads.csv as a pandas DataFrame (needs pandas)."""
        return _frame(self.loads)

    @property
    def bond_breaks(self) -> Dict[str, np.ndarray]:
        """bond_breaks.csv by column: time, the two elements, position (m), mode, stresses (Pa)."""
        return self._csv("bond_breaks.csv")

    @property
    def energy(self) -> Dict[str, np.ndarray]:
        """energy.csv by column: the energy budget of the ice (J) over tow time."""
        return self._csv("energy.csv")

    def stats(self, window: Optional[Tuple[float, float]] = None, peaks: Optional[str] = None) -> Dict[str, Any]:
        """The load statistics over ``window`` (t0, t1 in s of tow time; default the run's
        window), as ``icetank stats --json``: per component and for the ice load, the mean with
        its 95 % interval, std, max, min, failure-event peaks (``peaks="drop"``, the default, or
        ``"prominence"``) and the dominant frequency; ``warnings`` says when the window holds
        samples from before the first contact."""
        words: List[Any] = ["stats", str(self.dir), "--json"]
        if window is not None:
            t0, t1 = window
            words.append(f"--window={float(t0)!r}:{float(t1)!r}")
        if peaks is not None:
            words.append(f"--peaks={peaks}")
        v, _ = _command(words)
        assert isinstance(v, dict)
        return v

    @property
    def frame_paths(self) -> List[Path]:
        """The particle frames (VTU, in time order); ``frames.pvd`` holds them with the
        structure's for ParaView."""
        return sorted((self.dir / "frames").glob("particles_*.vtu"))

    def resume(self, threads: Optional[int] = None, progress: bool = True) -> "Run":
        """Goes on from the latest checkpoint of a stopped run (bit-identical to a run that was
        never stopped) and returns this run, finished."""
        _command(["run", "--resume", str(self.dir), *_flags(threads=threads, quiet=not progress)], threads)
        self._cache.clear()
        return self


def open_run(directory: PathLike) -> Run:
    """Opens a run directory written by ``Case.run``, ``icetank run``, a sweep or a repeat."""
    return Run(directory)


# --- the other commands --------------------------------------------------------------------


def _case_words(case: Union[Case, PathLike], preset: Optional[str], set: Optional[Mapping[str, Any]]) -> List[str]:
    if isinstance(case, Case):
        if preset is not None and preset != case.preset:
            raise CaseError(f"preset = {preset!r}: the case was loaded with preset {case.preset!r}")
        return case._words(_sets(set))
    return Case(case, preset, None)._words(_sets(set))


def lindqvist(
    case: Union[Case, PathLike, None] = None,
    *,
    preset: Optional[str] = None,
    set: Optional[Mapping[str, Any]] = None,
    thickness: Optional[float] = None,
    flexural_strength: Optional[float] = None,
    modulus: Optional[float] = None,
    poisson: Optional[float] = None,
    breadth: Optional[float] = None,
    stem_angle: Optional[float] = None,
    waterline_angle: Optional[float] = None,
    friction: Optional[float] = None,
    speed: Optional[float] = None,
    water_density: Optional[float] = None,
) -> Dict[str, Any]:
    """Lindqvist's (1989) level-ice resistance of a ship, from a ship case or from the inputs
    (m, Pa, degrees, m/s, kg/m³): ``r_c_n`` (crushing), ``r_b_n`` (bending), ``r_ice_n`` (N),
    ``psi_deg`` and the inputs used."""
    words: List[str] = ["lindqvist"]
    if case is not None:
        words += _case_words(case, preset, set)
    words += _flags(
        thickness=thickness,
        flexural_strength=flexural_strength,
        modulus=modulus,
        poisson=poisson,
        breadth=breadth,
        stem_angle=stem_angle,
        waterline_angle=waterline_angle,
        friction=friction,
        speed=speed,
        water_density=water_density,
        json=True,
    )
    v, _ = _command(words)
    assert isinstance(v, dict)
    return v


def calibrate(*, thickness: float, threads: Optional[int] = None, **options: Any) -> Any:
    """Virtual material tests, as ``icetank calibrate``: the options are its flags as keywords
    (``layers=3``, ``flexural=33.4e3``, ``compressive=55.3e3``, ``modulus=…``,
    ``method="cantilever"`` or ``"three-point"``, ``evaluate=True``, ``element_modulus=…``,
    ``bond_strength=…``, ``density=…``, ``curves="dir"``, …; SI units). Returns the result as a
    dict (a list of dicts for a resolution study, ``layers=[2, 3, 4]``)."""
    v, _ = _command(["calibrate", *_flags(thickness=thickness, threads=threads, **options), "--json"], threads)
    return v


def bench(*, particles: int = 50_220, steps: int = 2_000, warmup: int = 3_000, threads: Optional[int] = None) -> Dict[str, Any]:
    """Throughput of the standard bonded problem, as ``icetank bench --json``:
    ``particle_steps_per_s``, the time per phase, memory per element."""
    v, _ = _command(["bench", *_flags(particles=particles, steps=steps, warmup=warmup, threads=threads), "--json"], threads)
    assert isinstance(v, dict)
    return v


def sweep(
    case: Union[Case, PathLike],
    set: Mapping[str, Any],
    *,
    preset: Optional[str] = None,
    out: Optional[PathLike] = None,
    threads: Optional[int] = None,
    progress: bool = True,
) -> Table:
    """Runs the case over the values of one key and compares, as ``icetank sweep``:
    ``set={"ice.thickness": [0.03, 0.04, 0.05]}`` sweeps that key (exactly one list of
    values); other entries are fixed overrides. Returns sweep.csv as a :class:`Table`
    (``value``, ``mean_n`` with its 95 % interval, ``std_n``, ``max_n``, ``mean_peak_n``,
    ``lindqvist_n`` for ships, ``wall_s``). Finished runs in ``out`` are reused, stopped ones
    resumed."""
    lists = {k: v for k, v in set.items() if isinstance(v, (list, tuple, np.ndarray))}
    if len(lists) != 1:
        raise CaseError("set: give exactly one key with a list of values to sweep, e.g. {'ice.thickness': [0.03, 0.04]}")
    (key, values), = lists.items()
    if len(values) == 0:
        raise CaseError(f"{key}: give at least one value")
    fixed = {k: v for k, v in set.items() if k not in lists}
    words = ["sweep", *_case_words(case, preset, fixed)]
    words += ["--set", f"{key}=" + ",".join(_toml(v, key) for v in values)]
    words += _flags(out=out, threads=threads, quiet=not progress)
    _, directory = _command(words, threads)
    assert directory is not None
    return Table(_arrays(_native.read_csv(str(directory / "sweep.csv"))), directory)


def repeat(
    case: Union[Case, PathLike],
    seeds: int,
    *,
    first_seed: int = 1,
    preset: Optional[str] = None,
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[PathLike] = None,
    threads: Optional[int] = None,
    progress: bool = True,
) -> Table:
    """Runs the case with ``seeds`` seeds (``first_seed``, ``first_seed + 1``, …), as
    ``icetank repeat``. Returns repeat.csv as a :class:`Table` (``seed``, ``mean_n`` with its
    95 % interval, ``std_n``, ``max_n``, ``mean_peak_n``, ``broken_bonds``, ``wall_s``)."""
    words = ["repeat", *_case_words(case, preset, set)]
    words += _flags(seeds=seeds, first_seed=first_seed, out=out, threads=threads, quiet=not progress)
    _, directory = _command(words, threads)
    assert directory is not None
    return Table(_arrays(_native.read_csv(str(directory / "repeat.csv"))), directory)
