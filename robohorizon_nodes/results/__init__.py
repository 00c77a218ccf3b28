"""Results: what reads a training run back once it has run -- its directory, its evaluation on held-out seeds, the
results table (paper Table 1), plots, rollout videos, and the sweep that fills the table; ROS-free.

Map of the package:
    run_dirs.py       read_run: either kind of run directory (in-process, graph) -> RunInfo (checkpoint, reward
                      program, budget, every demo and training-episode seed)
    rollout_video.py  an Episode as an MP4 of its four views with reward and stage written over them
    results_table.py  per-run result JSONs -> TABLE.md (short / long tasks, mean ± std over training seeds)
    run_eval.py       evaluate_run: a run's policy on held-out seeds -> one result record; aggregate, save_result
    results_plot.py   success rate vs env steps across evaluated runs
    stage_plot.py     stage by stage, where each agent's episodes stop
    failure_modes.py  where failed episodes end, from their privileged task state (never grasped, lost the grasp,
                      still holding; the next stage's distances, the arm's motion)
    curves.py         training-episode learning curves of one-process and graph runs alike
    sweep.py          the table's grid (agents x tasks x seeds): train each run, then evaluate it; resumable

Imports run one way: run_dirs, rollout_video, results_table <- run_eval <- sweep (the table never imports the
evaluation: it reads the records evaluate_run wrote); the package sits above the trainer (train/) and the graph
(graph/), and neither imports it.
"""
