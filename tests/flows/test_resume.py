"""A run killed in the middle of a stage (SIGKILL: no cleanup) resumes into a complete, consistent output and store."""

import json
import os
import signal
import subprocess
import sys
import time

from tests.conftest import EXAMPLES, FAST, REPO


def test_a_killed_run_resumes_where_it_stopped(tmp_path, flow_env):
    store, out = tmp_path / "store", tmp_path / "out"
    command = [sys.executable, "-m", "flows.compose", f"example_dir={EXAMPLES / 'torus_capsule'}",
               f"output_dir={out}", f"store_dir={store}", *FAST]
    env = flow_env
    run = subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    interrupted = None
    while time.monotonic() < deadline and run.poll() is None:
        writing = list((store / "stages").glob("step[23]*/.*.tmp-*")) if (store / "stages").is_dir() else []
        if writing:  # Step 2 or 3 is computing into its temporary folder
            interrupted = writing[0].parent.name
            os.kill(run.pid, signal.SIGKILL)
            break
        time.sleep(0.05)
    run.wait()
    assert interrupted is not None, "the run ended before it could be killed in Step 2 or 3"
    assert not list((store / "stages" / interrupted).glob("*/record.json"))  # nothing half-written looks complete

    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["overall"]["intersection_free"] and metrics["stages"]["initialize"]["cached"]
    assert not metrics["stages"][interrupted]["cached"]  # recomputed from the start of the stage
    for name in ("fitted_accessory.obj", "composition.ply", "transform.json"):
        assert (out / name).is_file()
    for stage in metrics["stages"]:
        assert len(list((store / "stages" / stage).glob("*/record.json"))) == 1
    assert not list(store.rglob(".*.tmp-*"))  # the killed run's leftovers are gone
