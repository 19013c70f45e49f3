"""The peer benchmarks (benchmarks/bench_exudyn.py, bench_kane_chain.py): they run, and skip cleanly."""

import importlib.util
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_exudyn_skips_without_exudyn(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "exudyn", None)       # import exudyn raises ImportError
    monkeypatch.setattr(sys, "argv", ["bench_exudyn.py", "--no-fast"])
    assert _load("bench_exudyn").main() == 0
    assert "skipped, Exudyn is not installed" in capsys.readouterr().out


def test_hub_angle_and_modes():
    b = _load("bench_exudyn")
    assert b.theta(0.0) == 0.0
    assert b.theta(b.TS) == pytest.approx(b.OS * b.TS / 2, rel=1e-14)       # both branches meet
    assert b.theta(20.0) - b.theta(19.0) == pytest.approx(b.OS)
    phi = b.clamped_free_modes(b.np.array([0.0, b.L]), 4)
    assert phi[:, 0] == pytest.approx(0.0, abs=1e-9) and abs(phi[:, 1]) == pytest.approx(2.0, rel=1e-6)


def test_kane_flexible_one_link():
    k = _load("bench_kane_chain")
    dt, ops = k.kane_flexible(1, particles=3)
    assert dt > 0 and ops > 0


def _sleep(s):
    time.sleep(s)
    return s


def test_time_limit():
    k = _load("bench_kane_chain")
    assert k.limited(_sleep, (0.0,), 30) == ("ok", 0.0)
    assert k.limited(_sleep, (30.0,), 0.5) == ("timeout", None)
