"""ROS-free pieces of the actor/learner graph: what its nodes keep on disk, when they act, and how one graph is
started, supervised and read; the nodes themselves are nodes/, their ROS side ros/.

Map of the package:
    backoff.py            retry timing for every service call: exponential backoff with jitter, a "peer gone" flag
    durable_counter.py    a counter that never repeats a value across restarts (policy versions, episode ids)
    chunk_spool.py        the actor's on-disk spool of episode chunks the replay has not acknowledged yet
    policy_bundle.py      policy weights as message fields, and the actor's check before it loads them
    policy_versions.py    which learner state (updates, env steps) each published policy version is
    learner_cycle.py      the graph learner's cycle: prefetch, the update schedule, publish, checkpoint, resume
    split_sampler.py      one learner batch asked of the replay in equal parts (frame batches over the message cap)
    eval_rounds.py        periodic evaluation in graph mode: which seed on which weights, one record per round
    progress.py           training progress of a running graph, read from its nodes' log files
    readiness.py          which supervised nodes serve, not only run
    run_record.py         what a graph run directory records about itself: config, package versions, git sha
    supervisor_config.py  the supervisord configuration: one ``[program:x]`` per node process
    graph_spec.py         which processes make up one graph, and the command line of each
    demo_inputs.py        the expert demos a graph run starts from, made before any node starts
    launcher.py           start, inspect and stop one supervised graph (start_graph.sh, stop_graph.sh)

Imports run one way: durable_counter, policy_versions <- learner_cycle;
progress <- policy_versions, readiness; policy_versions <- eval_rounds; supervisor_config, policy_versions <-
graph_spec <- launcher (which also takes demo_inputs, readiness and run_record).
"""
