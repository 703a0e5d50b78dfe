"""The study of Sec. V and of graspkit's default run: baselines, experiments and their CSV store.

One module per experiment behind `base.Experiment`: the paper's `levels` (Sec. V-A), `neighbors`
(V-B), `complexity` (V-C), `neighborhood` (V-D), `sampling` (V-E), `heuristic` (V-F), `contacts`
(V-G), and graspkit's own `feasibility`, `best_known`, `anytime`. `experiments` runs any of them
as resumable tasks, `baselines` holds the random-sampling and closing baselines, `store` the CSV
every row goes to, `plots` what the figures share.
"""

from graspkit.study.experiments import EXPERIMENTS, Config, run_experiment

__all__ = ["EXPERIMENTS", "Config", "run_experiment"]
