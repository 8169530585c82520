"""The learnt models: configs, the batch they read, the blend, the networks and the baselines."""
