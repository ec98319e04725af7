"""The stacking world (Blocksworld): state, rules, expert, generator, PDDL, Gymnasium env."""
