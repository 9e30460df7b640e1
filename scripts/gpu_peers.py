"""The peers of `mxt bench gpu`: MuJoCo Warp and MJX (JAX) on the same MJCF.

`mxt bench gpu --peer-python PY` runs this file (embedded in mxt) under PY,
after its own measurements, with one JSON request on stdin:

    {"models": [{"label": "ant_reach_4", "path": "/tmp/.../ant_reach_4.xml"}],
     "worlds": [1024, 4096], "steps": 100, "seed": 0}

and reads one JSON object from stdout:

    {"versions": {"mujoco": ..., "jax": ..., "mujoco_warp": ..., "warp": ...},
     "results": [{"label": ..., "worlds": N,
                  "mjx": {"zero_sps": ..., "random_sps": ..., "first_s": ...},
                  "warp": {...}}]}

Figures are world-steps per second of `steps` steps from the reference
state, under zero controls and under seeded uniform controls within each
actuator's ctrlrange ([-1, 1] when unlimited); `first_s` is the first
step's latency (compilation included). A peer that is not installed, or
that refuses a model, gets {"error": "..."} in its entry: never fatal.

Run by hand: `python scripts/gpu_peers.py < request.json`.
"""

import inspect
import json
import os
import re
import sys
import time
import traceback

# JAX takes 75% of the GPU's memory at start by default, which would starve
# MuJoCo Warp (and mxt, when it runs again) of it.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def failure(e):
    """A peer's entry for an exception: its type, message and where it came from."""
    last = traceback.extract_tb(e.__traceback__)[-1:] if e.__traceback__ else []
    where = f" (at {last[0].filename}:{last[0].lineno})" if last else ""
    return {"error": f"{type(e).__name__}: {e}{where}"}


def load(mujoco, path):
    """The peer's MjModel of `path`. MuJoCo 4.1 (the peers' release) no longer
    reads geom/solmix; where every geom has the same solmix, the mixing weight
    is 1/2 whatever the value, so the attribute is dropped and the model is
    unchanged. Otherwise the peer cannot load it as written."""
    try:
        return mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        if "'solmix'" not in str(e):
            raise
        with open(path) as f:
            xml = f.read()
        values = set(re.findall(r'\ssolmix="([^"]*)"', xml))
        if len(values) > 1:
            raise ValueError(f"{e}; the geoms' solmix differ ({sorted(values)}), so it cannot be dropped") from None
        return mujoco.MjModel.from_xml_string(re.sub(r'\ssolmix="[^"]*"', "", xml))


def controls(np, mjm, nworld, steps, seed):
    """(steps, nworld, nu) uniform controls within each actuator's ctrlrange."""
    limited = np.asarray(mjm.actuator_ctrllimited).astype(bool)
    rng_ = np.asarray(mjm.actuator_ctrlrange).reshape(-1, 2)
    lo = np.where(limited, rng_[:, 0], -1.0)
    hi = np.where(limited, rng_[:, 1], 1.0)
    gen = np.random.default_rng(seed)
    return gen.uniform(lo, hi, size=(steps, nworld, mjm.nu)).astype(np.float32)


def max_counts(mujoco, mjm, ctrl):
    """Most contacts and constraint rows of one world in MuJoCo (C) over
    the control sequence: the per-world capacities MuJoCo Warp is given."""
    d = mujoco.MjData(mjm)
    ncon = nefc = 0
    for u in ctrl[:, 0, :]:
        d.ctrl[:] = u
        mujoco.mj_step(mjm, d)
        ncon, nefc = max(ncon, d.ncon), max(nefc, d.nefc)
    return ncon, nefc


def run_mjx(mujoco, np, mjm, nworld, ctrl):
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    mx = mjx.put_model(mjm)
    d0 = mjx.make_data(mx)
    start = jax.vmap(lambda _: d0)(jnp.arange(nworld))

    def one(d, u):
        return mjx.step(mx, d.replace(ctrl=u))

    step = jax.jit(jax.vmap(one))

    def roll(d, us):
        return jax.lax.scan(lambda d, u: (jax.vmap(one)(d, u), None), d, us)[0]

    roll = jax.jit(roll)
    zeros = jnp.zeros(ctrl.shape, jnp.float32)
    us = jnp.asarray(ctrl)
    t = time.perf_counter()
    jax.block_until_ready(step(start, zeros[0]))
    first = time.perf_counter() - t
    # Compiles the scan (same shapes for both timed runs).
    jax.block_until_ready(roll(start, zeros))
    out = {"first_s": first}
    for key, seq in (("zero_sps", zeros), ("random_sps", us)):
        t = time.perf_counter()
        jax.block_until_ready(roll(start, seq))
        out[key] = nworld * ctrl.shape[0] / (time.perf_counter() - t)
    out["device"] = str(jax.devices()[0])
    return out


def warp_data(mujoco, mjw, mjm, nworld, ncon, nefc):
    """put_data with room for twice the contacts and rows MuJoCo saw per
    world. The capacity arguments changed across MuJoCo Warp versions
    (`naconmax` for all worlds with `njmax` per world in recent ones); with
    an older signature the defaults are used and the entry says so."""
    mjd = mujoco.MjData(mjm)
    mujoco.mj_forward(mjm, mjd)
    params = inspect.signature(mjw.put_data).parameters
    kw = {}
    if "naconmax" in params and "njmax" in params:
        kw = {"naconmax": max(2 * ncon, 1) * nworld, "njmax": max(2 * nefc, 1)}
    return mjw.put_data(mjm, mjd, nworld=nworld, **kw), (kw or "defaults")


def run_warp(mujoco, np, mjm, nworld, ctrl):
    import warp as wp
    import mujoco_warp as mjw

    ncon, nefc = max_counts(mujoco, mjm, ctrl)
    m = mjw.put_model(mjm)
    out = {"cpu_max_ncon": ncon, "cpu_max_nefc": nefc}
    d, out["capacities"] = warp_data(mujoco, mjw, mjm, nworld, ncon, nefc)
    t = time.perf_counter()
    mjw.step(m, d)
    wp.synchronize()
    out["first_s"] = time.perf_counter() - t
    seq = wp.array(ctrl, dtype=float)
    steps = ctrl.shape[0]
    for key, random in (("zero_sps", False), ("random_sps", True)):
        d, _ = warp_data(mujoco, mjw, mjm, nworld, ncon, nefc)
        launch, graph = (lambda d=d: mjw.step(m, d)), False
        if wp.get_device().is_cuda:
            # One CUDA graph per step, as MuJoCo Warp's own benchmarks run it
            # (capturing records the step without running it).
            try:
                with wp.ScopedCapture() as capture:
                    mjw.step(m, d)
                launch, graph = (lambda g=capture.graph: wp.capture_launch(g)), True
            except Exception as e:  # noqa: BLE001 - fall back to plain launches
                out["graph_error"] = failure(e)["error"]
                d, _ = warp_data(mujoco, mjw, mjm, nworld, ncon, nefc)
                launch = lambda d=d: mjw.step(m, d)  # noqa: E731
        wp.synchronize()
        t = time.perf_counter()
        for k in range(steps):
            if random:
                wp.copy(d.ctrl, seq[k])
            launch()
        wp.synchronize()
        out[key] = nworld * steps / (time.perf_counter() - t)
        out["graph"] = graph
    out["device"] = str(wp.get_device())
    return out


def version(name):
    try:
        from importlib.metadata import version as v

        return v(name)
    except Exception:  # noqa: BLE001 - a missing package has no version
        return None


def main():
    # Only the result goes to stdout: whatever else writes there (MJX says
    # which optional backends it could not import, native libraries print
    # banners) goes to stderr, fd 1 included.
    result = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    request = json.load(sys.stdin)
    try:
        import numpy as np
        import mujoco
    except Exception as e:  # noqa: BLE001
        print(json.dumps({"error": f"numpy and mujoco are needed: {failure(e)['error']}"}), file=result)
        return
    versions = {n: version(n) for n in ("mujoco", "mujoco-mjx", "jax", "jaxlib", "mujoco-warp", "warp-lang")}
    # A missing package is one message, not one per row.
    missing = {}
    for peer, mod in (("mjx", "jax"), ("warp", "mujoco_warp")):
        try:
            __import__(mod)
        except Exception as e:  # noqa: BLE001
            missing[peer] = failure(e)
    results = []
    for spec in request["models"]:
        try:
            mjm = load(mujoco, spec["path"])
        except Exception as e:  # noqa: BLE001
            for n in request["worlds"]:
                results.append({"label": spec["label"], "worlds": n, "mjx": failure(e), "warp": failure(e)})
            continue
        for n in request["worlds"]:
            row = {"label": spec["label"], "worlds": n}
            ctrl = controls(np, mjm, n, request["steps"], request["seed"])
            for peer, run in (("warp", run_warp), ("mjx", run_mjx)):
                if peer in missing:
                    row[peer] = missing[peer]
                    continue
                try:
                    row[peer] = run(mujoco, np, mjm, n, ctrl)
                except Exception as e:  # noqa: BLE001 - reported in the row
                    row[peer] = failure(e)
            results.append(row)
    print(json.dumps({"versions": versions, "results": results}), file=result)


if __name__ == "__main__":
    main()
