"""The three decision stages as static subproblems: exact CP-SAT models and stage heuristics."""
