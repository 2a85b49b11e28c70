"""Env-steps per second of pegq's Python environments beside PettingZoo's MPE simple_tag,
stepped the same way in one run (docs/performance.md records the figures).

    pip install ./python mpe2==1.2.0
    python benches/python_env.py            # prints a Markdown table

Every env is stepped from Python with actions drawn up front, resetting when a game ends; a
vector env's step counts num_envs env-steps. The pegq games are the Table I setting (5
pursuers, evader speed 0.9, a 10 x 10 arena, relay pursuit); simple_tag is mpe2's default
(1 good agent, 3 adversaries, 2 obstacles), continuous_actions=False, max_cycles=25.
"""

import platform
import time

import numpy as np

import pegq

TABLE_I = {"pursuers": 5, "evader_speed": 0.9, "grid": 10.0}
SECONDS = 2.0


def rate(step, per_call):
    """Env-steps per second of `step` over about SECONDS of wall time (after a warm-up)."""
    for _ in range(10):
        step()
    calls, started = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - started) < SECONDS:
        for _ in range(50):
            step()
        calls += 50
    return calls * per_call / elapsed


def evader_env():
    env = pegq.EvaderEnv(**TABLE_I)
    env.reset(seed=0)
    actions = iter(np.random.default_rng(0).integers(0, 4, 10**7).tolist())

    def step():
        _, _, terminated, truncated, _ = env.step(next(actions))
        if terminated or truncated:
            env.reset()

    return rate(step, 1)


def vector_env(num_envs):
    env = pegq.EvaderVectorEnv(num_envs, **TABLE_I)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 4, (64, num_envs))
    k = [0]

    def step():
        env.step(actions[k[0] % 64])
        k[0] += 1

    return rate(step, num_envs)


def simple_tag():
    from mpe2 import simple_tag_v4

    env = simple_tag_v4.parallel_env(continuous_actions=False, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step():
        actions = {a: int(rng.integers(0, 5)) for a in env.agents}
        env.step(actions)
        if not env.agents:
            env.reset()

    return rate(step, 1)


def main():
    tag = simple_tag()
    rows = [("mpe2 simple_tag_v4 (parallel, stepped from Python)", tag)]
    rows.append(("pegq EvaderEnv (stepped from Python)", evader_env()))
    for n in (1, 64, 1024, 4096):
        rows.append((f"pegq EvaderVectorEnv, num_envs {n}", vector_env(n)))
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print("| env | env-steps/s | x simple_tag | us per env-step |")
    print("| --- | ---: | ---: | ---: |")
    for name, r in rows:
        print(f"| {name} | {r:,.0f} | {r / tag:,.1f} | {1e6 / r:.2f} |")


if __name__ == "__main__":
    main()
