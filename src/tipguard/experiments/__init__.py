"""Closed-loop experiments: scenarios, the runner and its metrics, reports, the run
engine, the paper validation and the randomised campaign."""
