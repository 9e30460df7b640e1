"""Python stepping throughput of mxt.gym.make_vec beside `mxt bench envs` and
Gymnasium's MuJoCo Ant-v5, measured in one run (a benchmark, not a test).

    python python/bench/bench_envs.py [--batch 64] [--steps 200] [--threads 1,N]

Rows, per thread count:
- `mxt bench envs`: the same measurement the command makes
  (mxt_env::bench::measure, run inside this extension, so with the same build);
- `mxt.gym.make_vec`: the VectorEnv stepped from Python with random actions
  drawn in numpy beforehand, over the same 64 worlds of the same mix;
- Ant-v5: `gymnasium.make("Ant-v5")` stepped alone, and 64 of them in a
  `SyncVectorEnv` (MuJoCo 4.0.1 through its Python bindings; 5 physics steps
  of 0.01 s per control step, against mxt's 10 of 0.005 s).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import mxt
import mxt.gym
from mxt import _mxt


def make_vec_rate(batch: int, steps: int, threads: int) -> float:
    venv = mxt.gym.make_vec(_mxt.bench_mix(8), batch, num_threads=threads)
    venv.reset(seed=0)
    rng = np.random.default_rng(1)
    low, high = venv.action_space.low, venv.action_space.high
    draws = [rng.uniform(low, high) for _ in range(steps + 5)]
    for a in draws[:5]:
        venv.step(a)
    t = time.perf_counter()
    for a in draws[5:]:
        venv.step(a)
    return batch * steps / (time.perf_counter() - t)


def ant_rate(steps: int, batch: int) -> tuple[float, float]:
    import gymnasium

    env = gymnasium.make("Ant-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    acts = [env.action_space.sample() for _ in range(steps * 5)]
    t = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    single = len(acts) / (time.perf_counter() - t)
    venv = gymnasium.make_vec("Ant-v5", num_envs=batch, vectorization_mode="sync")
    venv.reset(seed=0)
    venv.action_space.seed(0)
    acts = [venv.action_space.sample() for _ in range(steps)]
    t = time.perf_counter()
    for a in acts:
        venv.step(a)
    vec = batch * steps / (time.perf_counter() - t)
    return single, vec


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--threads", default=f"1,{os.cpu_count()}", help="comma-separated thread counts")
    p.add_argument("--rounds", type=int, default=3, help="best of this many rounds")
    args = p.parse_args()
    counts = sorted({int(x) for x in args.threads.split(",")})
    mix = _mxt.bench_mix(8)
    print(f"env benchmark: {args.batch} environments ({', '.join(mix)}), {args.steps} control steps, frame skip 10, mtg_v2_base_m")
    print(f"{'threads':>7}  {'mxt bench envs':>15}  {'make_vec (Python)':>18}  {'ratio':>6}")
    for n in counts:
        cli = max(_mxt.bench_envs(args.batch, args.steps, n)[0] for _ in range(args.rounds))
        py = max(make_vec_rate(args.batch, args.steps, n) for _ in range(args.rounds))
        print(f"{n:>7}  {cli:>15,.0f}  {py:>18,.0f}  {py / cli:>6.3f}")
    single, vec = ant_rate(args.steps, args.batch)
    print(f"Gymnasium Ant-v5 (MuJoCo {__import__('mujoco').__version__}): {single:,.0f} env steps/s alone, "
          f"{vec:,.0f} in SyncVectorEnv of {args.batch} (1 thread)")
    print("(env steps/s: control steps of single environments per second)")


if __name__ == "__main__":
    main()
