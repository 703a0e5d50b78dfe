"""The study of Sec. V and of graspkit's default run: baselines, experiments and their CSV store.

`experiments` defines the paper's experiments (Sec. V-A..V-G) and runs them as resumable tasks,
`outcomes` graspkit's own (feasibility, best known, anytime), `baselines` the random-sampling and
closing baselines, `store` the CSV every row goes to, `plots` the figures.
"""

from graspkit.study.experiments import EXPERIMENTS, Config, run_experiment

__all__ = ["EXPERIMENTS", "Config", "run_experiment"]
