"""The ``robohorizon`` command: one module per verb (``add_arguments`` + ``run``).

Map of the package:
    main.py           ``robohorizon <verb>``: finds the verb's module, imported only when that verb runs
    config_args.py    ``--preset`` and ``--set key=value``, the same two options for every verb with a config
    doctor.py         doctor: versions, robohorizon_msgs, localhost-only discovery, CPU/GPU
    tasks.py          tasks: the simulated tasks with horizon, stages and descriptions
    demos.py          demos: scripted-expert demonstrations into an episode store (+ demos.mcap)
    contact_sheet.py  contact-sheet: the four views at the key moments of one demo per task
    reward.py         reward: plan, write and gate a task's reward program, plot it on the demos
    pretrain.py       pretrain: the KMV-MAE on stored demos
    train.py          train: the supervised actor/learner graph (train_graph.py) or the one-process loop
    curves.py         curves: training-episode learning curves of several runs
    eval.py           eval: trained runs on held-out seeds, the per-run result JSONs
    table.py          table: the results table rebuilt from those JSONs
    sweep.py          sweep: a grid of agents x tasks x seeds trained and evaluated for the table

Imports run one way: config_args <- the verbs that take a config section; train_graph <- train; no verb imports
another. curves, eval, table and sweep call results/.
"""
