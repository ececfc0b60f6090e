"""The supervisor and what it uses each cycle.

``supervisor`` runs one controller on one machine and arm, checks each observation
(``plausibility``, ``tracking``), sizes its margins (``uncertainty``), estimates the
payload (``estimation``) and feeds measured loads back (``load_feedback``). Nothing here
imports a simulator: the machine and the arm are data.
"""
