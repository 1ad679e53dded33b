"""dirl's learning side, one module per stage of the pipeline (needs the `learn` extra, torch):

    data        expert demonstrations and DAgger's labelled data        (stage 1)
    dagger      the IL network trained on them, round by round           (stage 2)
    split       the IL net as perception (encoder) and action (actor)    (stage 3)
    rl/         DDPG, DIRL, AMDDPG: agent, learner, collector, loop     (stage 4)
    evaluate    one rollout function and the figures of a drive          (stage 5)
    report      tables, plots and the run's report                       (stage 6)

    config      every option, in one tree (TrainConfig); the CLI and files come from it
    nets        the networks; storage: crash-safe checkpoints and datasets
    pipeline    `python -m dirl.train`: the stages as one command
    experiments `python -m dirl.experiments`: the paper's comparison, DAgger against BC
    yardstick   the reference driver (the expert's steering, eq7's best speed plan)

Importing `dirl.learn` or `dirl.learn.config` does not import torch.
"""
