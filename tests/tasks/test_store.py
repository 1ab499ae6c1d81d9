"""The shared store: one lock per key, released when its holder dies; two runs at once compute each stage once."""

import json
import os
import signal
import subprocess
import sys
import time

from tasks.store import computed_here, key_lock, provenance
from tests.conftest import EXAMPLES, FAST, REPO

HOLD = """
import sys, time
from tasks.store import key_lock
with key_lock(sys.argv[1], "stages", "step1_tight_fit", "abc"):
    print("held", flush=True)
    time.sleep(600)
"""


def test_a_lock_held_by_a_killed_process_does_not_block(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    holder.send_signal(signal.SIGKILL)  # no cleanup: the lock file stays
    holder.wait()
    tic = time.monotonic()
    with key_lock(tmp_path, "stages", "step1_tight_fit", "abc"):
        assert time.monotonic() - tic < 5  # the kernel released the dead holder's lock


def test_a_record_tells_whether_this_process_computed_it():
    mine = {"computed_by": provenance()}
    assert computed_here(mine)
    assert not computed_here({"computed_by": {**mine["computed_by"], "pid": os.getpid() + 1}})
    assert not computed_here({})


def test_two_runs_started_together_on_one_store_compute_each_stage_once(tmp_path, flow_env):
    store = tmp_path / "store"
    env = flow_env
    runs = [subprocess.Popen([sys.executable, "-m", "flows.compose", f"example_dir={EXAMPLES / 'torus_capsule'}",
                              f"output_dir={tmp_path / f'out{k}'}", f"store_dir={store}", *FAST,
                              "pipeline=[init,step1,step2]"],
                             cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for k in range(2)]
    outputs = [run.communicate(timeout=400)[0] for run in runs]
    assert [run.returncode for run in runs] == [0, 0], outputs[0][-2000:] + outputs[1][-2000:]
    metrics = [json.loads((tmp_path / f"out{k}" / "metrics.json").read_text()) for k in range(2)]
    for stage in metrics[0]["stages"]:
        computed = [not m["stages"][stage]["cached"] for m in metrics]
        assert sum(computed) <= 1, (stage, computed)  # one computed it, the other reused it (or both cached)
        folders = list((store / "stages" / stage).iterdir())
        assert len(folders) == 1 and (folders[0] / "record.json").is_file()  # one key, one complete folder
        assert not list((store / "stages" / stage).glob(".*"))  # no temporary left behind
    assert sum(not m["stages"][s]["cached"] for m in metrics for s in m["stages"]) == len(metrics[0]["stages"])
    assert (tmp_path / "out0" / "transform.json").read_text() == (tmp_path / "out1" / "transform.json").read_text()
    for path in (p for p in store.rglob("*") if p.is_file() and "prefect" not in p.parts):
        assert path.stat().st_mode & 0o044 == 0o044, path  # readable by group and others (umask 022)
