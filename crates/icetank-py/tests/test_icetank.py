"""The Python package against the command line: same results, same files, same errors.

Run from the repository root after installing the package: ``pytest crates/icetank-py/tests``.
The command line compared with is ``$ICETANK_BIN`` when set (the Rust binary), else
``python -m icetank``.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import icetank

ROOT = Path(__file__).resolve().parents[3]
CASE = ROOT / "cases" / "cssrc" / "202.toml"

# A tiny variant of test #202 that reaches and breaks the ice within a fraction of a second
# (the same as the command line's tests use).
TINY = {
    "ice.length": 0.4,
    "ice.width": 0.4,
    "structure.start_x": 0.91,
    "structure.ramp": 0.02,
    "run.duration": 0.35,
    "run.settle": 0.05,
    "run.frame_interval": 0.1,
    "run.snapshots": 1,
    "run.window": [0.1, 0.35],
}


def cli(*args):
    exe = os.environ.get("ICETANK_BIN")
    prefix = [exe] if exe else [sys.executable, "-m", "icetank"]
    return subprocess.run([*prefix, *map(str, args)], cwd=ROOT, capture_output=True, text=True)


def tiny_sets():
    words = []
    for k, v in TINY.items():
        value = "[" + ", ".join(map(str, v)) + "]" if isinstance(v, list) else str(v)
        words += ["--set", f"{k}={value}"]
    return words


@pytest.fixture(scope="module")
def python_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("py") / "run"
    return icetank.load_case(CASE, preset="smoke", set=TINY).run(out=out, threads=1, progress=False, profile="host")


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    r = cli("run", CASE, "--preset", "smoke", *tiny_sets(), "--threads", "2", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == str(out)
    return icetank.open_run(out)


def test_python_and_the_command_line_write_byte_identical_outputs(python_run, cli_run):
    # One thread from Python, two from the command line: the same bits.
    for name in ["loads.csv", "bond_breaks.csv", "energy.csv"]:
        assert (python_run.dir / name).read_bytes() == (cli_run.dir / name).read_bytes(), name
    assert python_run.summary["ice_load_n"] == cli_run.summary["ice_load_n"]
    assert python_run.summary["bonds"]["broken"] > 0, "the tiny case breaks ice"
    # The Python run was profiled, which changed no bit: the CPU's profile is its phases.
    profile = python_run.profile
    assert profile["backend"] == "cpu" and profile["stepper"] is None
    phases = sum(p["seconds"] for p in profile["phases"])
    assert 0 < phases <= profile["wall_s"], profile
    with pytest.raises(icetank.RunError, match="not profiled"):
        cli_run.profile


def test_run_loads_equal_loads_csv(python_run):
    text = (python_run.dir / "loads.csv").read_text().splitlines()
    header = text[0].split(",")
    rows = np.array([[float(x) for x in line.split(",")] for line in text[1:]])
    loads = python_run.loads
    assert list(loads) == header
    for k, name in enumerate(header):
        np.testing.assert_array_equal(loads[name], rows[:, k], err_msg=name)
    assert loads["broken_bonds"].dtype == np.int64
    assert loads["time_s"].dtype == np.float64
    frame = python_run.loads_frame()
    assert list(frame.columns) == header and len(frame) == len(rows)
    # The summary's mean ice load is the mean of -F_x over its window.
    w0, w1 = python_run.summary["window_s"]
    t = loads["time_s"]
    inside = (t > w0) & (t <= w1)
    mean = python_run.summary["ice_load_n"]["mean"]
    assert abs(-loads["fx_n"][inside].mean() - mean) <= 0.02 * abs(mean) + 1e-9


def test_other_outputs_as_arrays(python_run):
    b = python_run.bond_breaks
    n = python_run.summary["bonds"]["broken"]
    assert len(b["time_s"]) == n and b["element_a"].dtype == np.int64
    assert set(b["mode"]) <= {"tensile", "shear", "crushing"}, set(b["mode"])
    e = python_run.energy
    assert "work_j" in e and len(e["time_s"]) > 0
    assert len(python_run.frame_paths) == 4 and all(p.suffix == ".vtu" for p in python_run.frame_paths)


def test_stats_over_a_window_match_the_command_line(python_run):
    s = python_run.stats(window=(0.1, 0.3))
    r = cli("stats", python_run.dir, "--window", "0.1:0.3", "--json")
    assert r.returncode == 0, r.stderr
    assert s == json.loads(r.stdout)
    assert s["window_s"] == [0.1, 0.3]


def test_a_bad_key_raises_case_error_with_its_path():
    with pytest.raises(icetank.CaseError, match=r"ice\.thicknes.*expected one of.*thickness"):
        icetank.load_case(CASE, preset="smoke", set={"ice.thicknes": 0.04})
    with pytest.raises(icetank.CaseError, match=r"ice\.thickness.*out of range.*\[0\.001, 5\]"):
        icetank.load_case(CASE, set={"ice.thickness": -1.0})
    with pytest.raises(icetank.CaseError, match="preset"):
        icetank.load_case(CASE, preset="no-such-preset")
    with pytest.raises(icetank.CaseError, match="thickness"):
        icetank.calibrate(thickness=-0.03, layers=2, evaluate=True)
    with pytest.raises(icetank.CaseError, match=r"invalid value '-5' for '--particles"):
        icetank.bench(particles=-5)
    with pytest.raises(icetank.CaseError, match="backend"):
        icetank.load_case(CASE, preset="smoke").run(backend="quantum")
    with pytest.raises(icetank.CaseError, match="no such run directory"):
        icetank.open_run(ROOT / "no" / "such" / "run")
    # CaseError is a ValueError: ordinary Python code catches it.
    assert issubclass(icetank.CaseError, ValueError) and issubclass(icetank.RunError, RuntimeError)


def test_check_and_to_toml_describe_the_case_as_it_will_run():
    case = icetank.load_case(CASE, preset="smoke", set={"ice.thickness": 0.04})
    info = case.check()
    r = cli("check", CASE, "--preset", "smoke", "--set", "ice.thickness=0.04", "--json")
    assert r.returncode == 0, r.stderr
    expected = json.loads(r.stdout)
    for key in ["n_particles", "n_bonds", "dt_s", "steps", "layers", "window_s"]:
        assert info[key] == expected[key], key
    assert "thickness = 0.04" in case.to_toml()


def test_lindqvist_matches_the_command_line():
    flags = dict(thickness=0.03, flexural_strength=5e5, modulus=2e9, breadth=1.0, stem_angle=30.0,
                 waterline_angle=20.0, friction=0.1, speed=1.0)
    v = icetank.lindqvist(**flags)
    words = []
    for k, x in flags.items():
        words += ["--" + k.replace("_", "-"), x]
    r = cli("lindqvist", *words, "--json")
    assert r.returncode == 0, r.stderr
    assert v == json.loads(r.stdout)
    # Lindqvist adds the submersion resistance and a speed factor above 1 to crushing + bending.
    assert v["r_ice_n"] > v["r_c_n"] + v["r_b_n"] > 0


def test_a_run_interrupted_from_python_resumes_from_the_command_line(tmp_path, python_run):
    out = tmp_path / "interrupted"
    script = f"""
import signal, sys, icetank
# Python leaves SIGINT ignored when it starts with it ignored (a background job of a
# non-interactive shell, as some CI runners start it): give it the usual handler.
signal.signal(signal.SIGINT, signal.default_int_handler)
case = icetank.load_case({str(CASE)!r}, preset="smoke", set={TINY!r})
try:
    case.run(out={str(out)!r}, threads=1, progress=False, checkpoint_every="0.05")
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(3)
print("finished", flush=True)
"""
    child = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not (out / "checkpoint.prev.bin").exists():
        assert child.poll() is None, child.communicate()
        assert time.time() - t0 < 120, "no second checkpoint appeared"
        time.sleep(0.02)
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=120)
    assert child.returncode == 3 and "KeyboardInterrupt" in stdout, (child.returncode, stdout, stderr)
    assert not (out / "summary.json").exists()
    assert (out / "checkpoint.bin").exists()
    r = cli("run", "--resume", out, "--quiet", "--threads", "2")
    assert r.returncode == 0, r.stderr
    for name in ["loads.csv", "bond_breaks.csv"]:
        assert (out / name).read_bytes() == (python_run.dir / name).read_bytes(), name


def test_a_run_releases_the_gil(tmp_path):
    import threading

    case = icetank.load_case(CASE, preset="smoke", set=TINY)
    worker = threading.Thread(target=case.run, kwargs=dict(out=tmp_path / "gil", threads=1, progress=False))
    t0 = time.perf_counter()
    worker.start()
    ticks = 0
    while worker.is_alive():
        ticks += 1  # Python work on this thread while the engine runs on its own
        time.sleep(0.001)
    elapsed = time.perf_counter() - t0
    assert icetank.open_run(tmp_path / "gil").finished
    # Held for the whole run, the GIL would leave this loop a handful of turns; released, it
    # turns about once a millisecond (allow a factor of 20 for a busy machine).
    assert elapsed > 1.0 and ticks > 50 * elapsed, (ticks, elapsed)


def test_sweep_returns_its_table_and_reuses_finished_runs(tmp_path):
    out = tmp_path / "sweep"
    case = icetank.load_case(CASE, preset="smoke", set=TINY)
    t = icetank.sweep(case, set={"structure.speed": [0.05, 0.1]}, out=out, threads=1, progress=False)
    assert t.dir == out
    np.testing.assert_array_equal(t["value"], [0.05, 0.1])
    assert set(t) >= {"mean_n", "std_n", "max_n", "wall_s"}
    assert np.all(t["max_n"] >= t["mean_n"])
    assert len(t.frame()) == 2
    # Run again: both members are reused, the table is the same.
    again = icetank.sweep(case, set={"structure.speed": [0.05, 0.1]}, out=out, threads=2, progress=False)
    np.testing.assert_array_equal(again["mean_n"], t["mean_n"])
    with pytest.raises(icetank.CaseError, match="exactly one"):
        icetank.sweep(case, set={"structure.speed": 0.1})


def test_the_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("ICETANK_TOUR_OUT", str(tmp_path / "tour"))
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    path = ROOT / "examples" / "python" / "tour.ipynb"
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert icetank.open_run(tmp_path / "tour").finished
