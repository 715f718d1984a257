"""Tasks: what an episode asks and how it is scored, separate from the simulation."""
