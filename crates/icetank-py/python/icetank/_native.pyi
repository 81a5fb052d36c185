"""Type stubs of the compiled module ``icetank._native`` (the Rust side of the package)."""

from typing import Dict, List, Optional, Tuple, Union

class CaseError(ValueError):
    """Bad input: the message names the key path (or argument) and what would be valid."""

class RunError(RuntimeError):
    """A run or test that could not finish (the engine's guards, a file that cannot be written)."""

def command(args: List[str], threads: Optional[int] = None) -> Tuple[Optional[str], Optional[str]]:
    """Runs one icetank command (words without the program name) in this process, with the GIL
    released; returns (its --json object as text, the directory it wrote). Ctrl-C stops a run
    after a checkpoint and raises KeyboardInterrupt."""

def cli(args: List[str]) -> int:
    """The command line (program name first); returns the exit code: 0 done, 1 failed, 2 bad input."""

def load_case(path: str, preset: Optional[str] = None, sets: List[str] = ...) -> Tuple[str, str]:
    """Loads and checks a case: (its name, the merged case as TOML). Raises CaseError."""

def read_csv(path: str) -> Dict[str, Union[List[int], List[float], List[str]]]:
    """A CSV output as columns in header order (int, float with NaN for empty fields, or str)."""

def version() -> str:
    """Version, commit, backends and CPU kernels of this build (and the one in use)."""
