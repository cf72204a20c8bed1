"""The quadfibs CLI, evaluation, metrics, statistics, plots and the paper reproduction."""
