"""The one-process trainer: env -> encoder -> Policy -> replay -> Learner, its periodic evaluation, and the BC-alone
baseline's loop; ROS-free. The actor/learner graph (graph/, nodes/) is measured against this loop.

Map of the package:
    config.py              the ``train`` config section: the loop's schedule, evaluation and checkpointing
    variants.py            agent variants (the results table's rows) as config, one YAML per agent
    rewards.py             the run's gated reward program and dense rewards of Episodes from it
    collect.py             Collector: env -> front image -> encoder -> Policy -> action, recorded as an Episode
    run_collector.py       the Collector of a run (env at the encoder's resolution, the policy's own encoder under
                           agent.mae_online, the run's rewards): one builder for training and for saved-run evaluation
    evaluate.py            success rate of the front-view policy over held-out seeds, eval mode
    reference_policies.py  the scripted expert and uniform random actions: what bounds an evaluation
    metrics.py             RUN_DIR/metrics.jsonl, TensorBoard scalars, the curve PNG
    agent_kinds.py         the registry of agent kinds (world model, BC alone): build, schedule, saved-run classes
    demos.py               the demo store: generate the expert's demos, load them, label them, fill the replay's
                           demo pool (the graph's replay_node fills it the same way)
    session.py             the wiring of one run: its replay
    update_schedule.py     when a learner may update (demo-only first, then one per train_ratio env steps); the
                           graph's learner_node follows the same object
    loop.py                TrainLoop: demo-only pretraining, then env steps and learner updates alternating
    run_builder.py         one run's parts (encoder, seeds checked, learner + policy, replay with demos, Collector,
                           metrics, TrainLoop) from its task, agent kind, variant and run directory

Imports run one way: collect <- run_collector, evaluate <- loop <- run_builder (which also takes config and metrics). Reading a finished run
back (evaluation of saved runs, the results table, plots, sweeps) is results/, which imports this package and
never the other way round.
"""
