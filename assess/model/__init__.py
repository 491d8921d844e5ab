"""The learned model: outcomes, durations, the model with its partial pooling, the posterior, the
pooling estimators, deviations and diagnoses."""
