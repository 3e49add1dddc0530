"""The three decision stages as static subproblems: their exact CP-SAT models and stage heuristics."""
