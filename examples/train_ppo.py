"""Train a PPO policy on ``tensegrity_mpc/Navigate-v0`` with stable-baselines3.

A starting point for reinforcement-learning baselines, not a tuned one: a few minutes on
``flat`` teach a policy little. Needs the ``rl`` extra (``pip install -e ".[rl]"``).

    .venv/bin/python examples/train_ppo.py --minutes 2 --course flat --out runs/ppo

Prints the mean episode return and progress every ``--report-every`` environment steps;
writes the policy to ``OUT/policy.zip`` at the end.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium

import tensegrity_mpc  # noqa: F401  (registers the environment)
from tensegrity_mpc.envs import ENV_ID


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--course", default="flat")
    parser.add_argument("--minutes", type=float, default=2.0, help="wall-clock training time")
    parser.add_argument("--steps", type=int, default=None, help="stop after this many steps")
    parser.add_argument("--control-periods", type=int, default=10, help="10 ms periods per step")
    parser.add_argument("--episode-seconds", type=float, default=20.0, help="s per episode")
    parser.add_argument("--envs", type=int, default=1, help="environments in one vector")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report-every", type=int, default=1024, help="environment steps")
    parser.add_argument("--out", type=Path, default=None, help="folder for policy.zip")
    args = parser.parse_args(argv)
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError:
        print('error: stable-baselines3 is missing: pip install -e ".[rl]"', file=sys.stderr)
        return 2

    def make() -> gymnasium.Env:
        return gymnasium.make(
            ENV_ID,
            course=args.course,
            control_periods=args.control_periods,
            time_limit=args.episode_seconds,
        )

    environment = make_vec_env(make, n_envs=args.envs, seed=args.seed)
    deadline = time.monotonic() + 60.0 * args.minutes
    limit = args.steps

    class Progress(BaseCallback):
        """Prints progress; stops at the deadline or after ``--steps``."""

        def __init__(self) -> None:
            super().__init__()
            self.returns: list[float] = []
            self.total = 0.0
            self.next_report = args.report_every

        def _on_step(self) -> bool:
            for reward, done in zip(self.locals["rewards"], self.locals["dones"], strict=True):
                self.total += float(reward)
                if done:
                    self.returns.append(self.total)
                    self.total = 0.0
            if self.num_timesteps >= self.next_report:
                self.next_report += args.report_every
                recent = self.returns[-10:]
                mean = sum(recent) / len(recent) if recent else float("nan")
                print(
                    f"steps {self.num_timesteps:7d}  episodes {len(self.returns):4d}  "
                    f"mean return of the last 10 (m of progress) {mean:+.3f}",
                    flush=True,
                )
            return time.monotonic() < deadline and (limit is None or self.num_timesteps < limit)

    model = PPO("MlpPolicy", environment, n_steps=256, batch_size=64, seed=args.seed, verbose=0)
    model.learn(total_timesteps=10**9 if limit is None else limit, callback=Progress())
    print(f"trained for {model.num_timesteps} environment steps")
    if args.out is not None:
        from tensegrity_mpc.io import atomic_output_path

        args.out.mkdir(parents=True, exist_ok=True)
        with atomic_output_path(args.out / "policy.zip") as temporary:  # keeps ".zip"
            model.save(temporary)
        print(f"policy in {args.out / 'policy.zip'}")
    environment.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
