"""The run directories committed under experiments/results stay readable: an option removed from the
config must be retired (rundir.RETIRED) with the value that meant what the code now does, or every
report and figure of those runs stops with an error (it happened: 257 committed runs held a removed
train.variants_as_data)."""
import pathlib

import pytest
import yaml

from pddpg_jax import rundir
from pddpg_jax.config import config_of_run

RESULTS = pathlib.Path(__file__).resolve().parents[1] / "experiments" / "results"
RUNS = sorted(p.parent for p in RESULTS.rglob("config.yaml"))


def test_every_committed_run_config_reads():
    assert len(RUNS) > 100  # the laptop study, the paper grids, the defaults and the quick look
    unreadable = []
    for run in RUNS:
        try:
            config_of_run(rundir.saved_config(str(run)))
        except Exception as e:  # noqa: BLE001  any failure is listed, not only the first
            unreadable.append(f"{run.relative_to(RESULTS)}: {e}")
    assert not unreadable, "\n".join(unreadable[:5]) + f"\n({len(unreadable)} in all)"


def write_config(path, section, key, value):
    run = path / "run"
    run.mkdir(parents=True)
    saved = yaml.safe_load((RUNS[0] / "config.yaml").read_text())
    saved.setdefault(section, {})[key] = value
    (run / "config.yaml").write_text(yaml.safe_dump(saved))
    return str(run)


@pytest.mark.parametrize("section, key", sorted(rundir.RETIRED))
def test_a_retired_option_reads_at_its_kept_value_and_is_refused_at_another(tmp_path, section, key):
    kept = rundir.RETIRED[(section, key)][0]
    assert key not in rundir.saved_config(write_config(tmp_path / "kept", section, key, kept)).get(section, {})
    other = "something else" if isinstance(kept, str) else (not kept if isinstance(kept, bool) else 7)
    with pytest.raises(rundir.RunDirError, match=f"{section}.{key}=.*no longer has"):
        rundir.saved_config(write_config(tmp_path / "other", section, key, other))
