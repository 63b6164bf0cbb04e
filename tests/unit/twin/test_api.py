"""The notebook surface: cheap imports, lazy names, results with fields and units."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twin

ROOT = Path(__file__).resolve().parents[3]


def run_python(code: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=timeout, cwd=ROOT)


def test_light_imports_load_neither_numba_nor_scipy():
    out = run_python("import sys, twin, twin.signals, twin.params, bridges.codec\n"
                     "heavy = ('numba', 'scipy', 'twin.model')\n"
                     "print(sorted(m for m in heavy if m in sys.modules))")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_compiling_modules_configure_the_source_keyed_numba_cache():
    out = run_python("import os; os.environ.pop('NUMBA_CACHE_DIR', None)\n"
                     "import twin.integrate, twin.numba_cache as c\n"
                     "from numba.core import config\n"
                     "print(c.CACHE_DIR == config.CACHE_DIR, os.path.basename(c.CACHE_DIR))")
    assert out.returncode == 0, out.stderr
    same, name = out.stdout.split()
    assert same == "True" and re.fullmatch(r"numba-[\d.]+-[0-9a-f]{16}", name)


def test_the_public_names_are_lazy_and_documented():
    for name in ("simulate", "song2025", "Drive", "replay", "VirtualSensor"):
        assert name in dir(twin)
        obj = getattr(twin, name)
        assert obj.__doc__, name
    for fn in (twin.simulate, twin.replay, twin.song2025):
        doc = fn.__doc__
        assert all(h in doc for h in ("Parameters" if fn is not twin.song2025 else "Returns",
                                      "Returns", "Examples")), fn.__name__
    for name in twin.__all__:  # every advertised name resolves
        assert getattr(twin, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        twin.simulat  # noqa: B018


def test_a_simulation_result_knows_its_fields_and_units():
    r = twin.simulate(duration_s=0.01, settle_s=0.01)
    keys = r.keys()
    assert keys[0] == "t_s" and {"dte_m", "x_p_m", "a_yp", "mesh_stiffness_N_per_m"} <= set(keys)
    assert len(keys) == len(set(keys))
    units = r.units
    assert units["t_s"] == "s" and units["dte_m"] == "m" and units["vx_p"] == "m/s"
    assert units["a_xg"] == "m/s^2" and units["mesh_stiffness_N_per_m"] == "N/m"
    assert all(units[k] for k in keys), [k for k in keys if not units[k]]
    d = r.to_dict()
    assert list(d) == keys and all(v.shape == (100,) for v in d.values())
    assert np.array_equal(d["dte_m"], r.aux[:, r.keys().index("dte_m") - 1])
    assert d["t_s"][-1] == pytest.approx(0.02)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install pandas"):
            r.to_pandas()
    else:
        frame = r.to_pandas()
        assert frame.index.name == "t_s" and list(frame.columns) == keys[1:]


def test_the_readme_example_is_the_file_the_tests_run_and_it_runs():
    snippet = (ROOT / "docs" / "api_example.py").read_text()
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## From Python", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert block == snippet
    assert len([line for line in snippet.splitlines() if line.strip()]) == 5
    out = run_python(snippet)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()
    assert first.startswith("['t_s', ") and first.endswith(" m")
    dte_um = float(re.search(r"DTE (\S+) um", second).group(1))
    assert 50.0 < dte_um < 200.0  # b_0 = 50 um of backlash plus the mesh deflection


def test_python_dash_m_twin_is_the_command_line():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-m", "twin", "--version"], capture_output=True,
                         text=True, env=env, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert twin.__version__ in out.stdout + out.stderr


def test_replay_gives_the_twins_outputs_over_a_recording():
    rec = ROOT / "recordings" / "constant_1000rpm_10um.mcap"
    out = twin.replay(str(rec), estimator="none")
    states = out.states
    assert len(states) > 100 and "center_distance_m" in states.keys()
    assert states.units["center_distance_m"] == "m"
    l = states.to_dict()["center_distance_m"]
    # the drive's mean centre distance is the static equilibrium's under the mean torques
    from twin.model import A_L, build_model
    from twin.simulation import static_equilibrium

    model = build_model(twin.song2025())
    y_eq = static_equilibrium(model, 300.0, 300.0)
    l_eq = model.derivative(0.0, y_eq, model.constant_segment(1.0, speed_rad_s=0.0))[1][A_L]
    assert abs(l.mean() - l_eq) < 2e-6
    assert out.summary.accepted > 0 and out.summary.rejected == 0


def test_every_compiled_kernel_caches_in_the_source_keyed_directory():
    """numba picks the cache directory when a function is decorated: every module that
    compiles must have configured it first (by importing twin.numba_cache)."""
    code = """
import importlib, os, pkgutil, sys
os.environ.pop('NUMBA_CACHE_DIR', None)
import twin
from numba.core.registry import CPUDispatcher
names = [m.name for m in pkgutil.iter_modules(twin.__path__, 'twin.')]
for name in names:
    importlib.import_module(name)
import twin.numba_cache as c
checked, wrong = 0, []
for name in names:
    for attr, obj in vars(sys.modules[name]).items():
        cache = getattr(obj, '_cache', None) if isinstance(obj, CPUDispatcher) else None
        if cache is not None and hasattr(cache, '_cache_path'):
            checked += 1
            if not cache._cache_path.startswith(c.CACHE_DIR):
                wrong.append(f'{name}.{attr}')
print(checked, wrong)
"""
    out = run_python(code)
    assert out.returncode == 0, out.stderr
    checked, wrong = out.stdout.split(" ", 1)
    assert int(checked) >= 20 and wrong.strip() == "[]", out.stdout


def test_the_live_warm_up_compiles_every_kernel_a_block_needs():
    """A live twin compiles before it says it is ready (``twin.cli.live.warm_up``); a kernel
    left to the first block made a twin on a cold cache fall 1.5 s behind its plant. After
    the warm-up, real blocks through the loop compile nothing more."""
    code = """
import importlib, pkgutil, sys
import twin
from numba.core.registry import CPUDispatcher
from bridges.sources import McapSource, decode_input
from twin.cli.live import make_tracker, warm_up
from twin.loop import IterSource, TwinLoop
from twin.params import song2025

def compiled():
    out = {}
    for m in [m.name for m in pkgutil.iter_modules(twin.__path__, 'twin.')]:
        mod = importlib.import_module(m)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f'{m}.{attr}'] = len(obj.signatures)
    return out

params = song2025()
tracker = make_tracker(params, 'ukf')
warm_up(tracker, params)
before = compiled()
msgs = [m for m in McapSource('recordings/constant_1000rpm_10um.mcap')._msgs
        if m.log_time_ns <= 60_000_000]
s = TwinLoop(tracker).run(IterSource(decode_input(m.topic.lstrip('/'), m.payload)
                                     for m in msgs))
after = compiled()
print(s.blocks, sorted(k for k in after if after[k] != before.get(k, 0)))
"""
    out = run_python(code, timeout=600.0)
    assert out.returncode == 0, out.stderr
    blocks, new = out.stdout.strip().split(" ", 1)
    assert int(blocks) >= 5 and new == "[]", out.stdout
