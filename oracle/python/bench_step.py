"""MuJoCo's side of `mxt bench step`.

Reads one JSON request on stdin:
  {"xml": str, "ctrl": [[...nu] * nstep], "rounds": int,
   "batch": int, "batch_ctrl_offset": int, "threads": [int, ...]}
and prints one JSON object: the MuJoCo version and, in steps per second
(best of `rounds`), `rollout` (mujoco.rollout, one environment, one thread),
`loop` (a Python loop of mj_step that sets ctrl each step, so it includes
Python's per-call overhead) and `batch` {threads: steps/s} (mujoco.rollout
over `batch` environments with one MjData per thread), plus contact and
constraint counts and instability warnings seen by the loop.
"""

import json
import sys
import time

import numpy as np


def main():
    req = json.loads(sys.stdin.read())
    import mujoco
    from mujoco import rollout

    m = mujoco.MjModel.from_xml_string(req["xml"])
    d = mujoco.MjData(m)
    # One row per step (rows are empty for a model without actuators).
    ctrl = np.asarray(req["ctrl"], dtype=np.float64).reshape(len(req["ctrl"]), m.nu)
    nstep = ctrl.shape[0]
    rounds = max(1, int(req["rounds"]))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_resetData(m, d)
    mujoco.mj_getState(m, d, state0, spec)

    def best(f, steps):
        b = float("inf")
        for _ in range(rounds):
            t = time.perf_counter()
            f()
            b = min(b, time.perf_counter() - t)
        return steps / b

    out = {"mujoco": mujoco.__version__, "nstep": nstep}

    # Single environment through rollout (no Python per step).
    states = np.zeros((1, nstep, state0.size))
    sens = np.zeros((1, nstep, m.nsensordata))
    c1 = ctrl[None]

    def one():
        rollout.rollout(m, d, state0[None], c1, state=states, sensordata=sens)

    one()  # warm-up
    out["rollout"] = best(one, nstep)

    # A Python mj_step loop, ctrl set each step as mxt's loop does.
    stats = {"ncon": 0, "nefc": 0, "steps": 0}

    def loop():
        mujoco.mj_resetData(m, d)
        for k in range(nstep):
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d)
            stats["ncon"] += d.ncon
            stats["nefc"] += d.nefc
        stats["steps"] += nstep

    out["loop"] = best(loop, nstep)
    out["mean_ncon"] = stats["ncon"] / max(1, stats["steps"])
    out["mean_nefc"] = stats["nefc"] / max(1, stats["steps"])
    w = {}
    for name, idx in (("qpos", mujoco.mjtWarning.mjWARN_BADQPOS), ("qvel", mujoco.mjtWarning.mjWARN_BADQVEL),
                      ("qacc", mujoco.mjtWarning.mjWARN_BADQACC)):
        w[name] = int(d.warning[idx].number)
    out["warnings"] = w

    # Batched rollout: one MjData per thread.
    nb = int(req["batch"])
    off = int(req["batch_ctrl_offset"])
    if nb > 0:
        idx = (np.arange(nstep)[None, :] + off * np.arange(nb)[:, None]) % nstep
        cb = ctrl[idx]
        sb = np.zeros((nb, nstep, state0.size))
        senb = np.zeros((nb, nstep, m.nsensordata))
        init = np.tile(state0, (nb, 1))
        out["batch"] = {}
        for nt in req["threads"]:
            datas = [mujoco.MjData(m) for _ in range(int(nt))]

            def many():
                rollout.rollout(m, datas, init, cb, state=sb, sensordata=senb, persistent_pool=True)

            many()
            out["batch"][str(nt)] = best(many, nb * nstep)
        rollout.shutdown_persistent_pool()
    print(json.dumps(out))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # the caller reports it with the scene's name
        print(json.dumps({"error": f"{type(e).__name__}: {e}"}))
        sys.exit(1)
