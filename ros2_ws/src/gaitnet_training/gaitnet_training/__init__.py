"""Training and evaluation libraries of GaitNet: the PPO environment (env), the batched
rollout engine (rollout) and the episode loop (loop), PPO (ppo), cost-map collection and
training (collect_costmaps, costs, train_costmap), the evaluation grid (evaluation) and the
results report (make_results). The commands are the thin scripts in the repository's
training/ folder (training/README.md lists them)."""
