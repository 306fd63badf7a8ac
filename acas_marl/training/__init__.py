"""Training: hyperparameter files, the training VecEnv, the SB3 callback and the trainer that
writes a run directory (:mod:`acas_marl.run_record`)."""
