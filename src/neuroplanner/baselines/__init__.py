"""Classical baselines: the swap domain in PDDL, and a pyperplan replanner."""
