"""Policies that plug into the env: the Bayesian learner and the LDE, full-observer and ACL
agents. Nothing here imports the simulator: agents see observations, rewards and infos."""
