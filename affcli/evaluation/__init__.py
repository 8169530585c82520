"""Evaluation of models on tuple sets: the evaluator, loading a checkpoint for evaluation, the tables of `affcli eval`."""
