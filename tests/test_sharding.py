"""Sharding over 4 forced CPU devices, in a subprocess (the device count is fixed at JAX start-up)."""
import os
import subprocess
import sys


def test_sharded_seeds_and_sharded_envs_equal_single_device_runs():
    script = os.path.join(os.path.dirname(__file__), "sharding_check.py")
    proc = subprocess.run([sys.executable, script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "seeds: ok" in proc.stdout and "envs: ok" in proc.stdout
