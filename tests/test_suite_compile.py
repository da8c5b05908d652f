"""experiments/suite_compile.py: a compile log and pytest's durations summed per test file."""
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_sums_each_files_compile_seconds_beside_its_durations(tmp_path):
    log, durations = tmp_path / "compile.jsonl", tmp_path / "suite.log"
    log.write_text("\n".join(json.dumps(r) for r in [
        {"test": "tests/test_a.py::test_one", "backend_compile_duration": 2.0, "jaxpr_trace_duration": 0.5},
        {"test": "tests/test_a.py::test_two[x]", "backend_compile_duration": 3.0},
        {"test": "tests/test_b.py::test_three", "backend_compile_duration": 1.0, "compile_time_saved_sec": 4.0}]) + "\n")
    durations.write_text("12.00s call     tests/test_a.py::test_one\n1.50s setup    tests/test_a.py::test_two[x]\n"
                         "30.00s call     tests/test_b.py::test_three\n")
    out = subprocess.run([sys.executable, str(ROOT / "experiments" / "suite_compile.py"), str(log), "--durations",
                          str(durations)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith("| tests/") or line.startswith("| all")]
    assert rows == ["| tests/test_b.py | 30 | 0 | 0 | 1 | 0 | 4 |", "| tests/test_a.py | 14 | 0 | 0 | 5 | 0 | 0 |",
                    "| all | 44 | 0 | 0 | 6 | 0 | 4 |"], out.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "experiments" / "suite_compile.py"), str(durations)],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "is not a PDDPG_TEST_COMPILE_LOG file" in bad.stderr
