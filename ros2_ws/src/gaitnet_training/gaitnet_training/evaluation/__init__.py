"""The evaluation grid: policy spec, episode runner, report and command line."""
