"""Stage 4, RL: `agent` (the DDPG update, K members at once), `learner` (each algorithm's agent
and what the ring stores), `collector` (the training cars), `loop` (collect and learn),
`noise` (OU exploration), `nstep` (n-step transitions)."""
