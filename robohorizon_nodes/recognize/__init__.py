"""Recognize (paper §3.2): task -> multi-stage plan (Stage 1) -> staged dense reward program (Stage 2), gated.

Map of the package:
    config.py        the ``recognize`` config section: which backend writes reward programs, the gate's limits
    contract.py      what a reward program is: what every backend (LLM or plan compiler) hands the gate
    prompts.py       the two prompt stages (Appendix "Data Flow for Stage 1/2"), filled from a task spec
    compiler.py      the offline plan compiler: a task spec's stages -> Stage-1 plan text + Stage-2 program
    hand_rewards.py  programs not written by an LLM: ``manual`` (by hand, per task) and ``sparse`` (success only)
    stepwise.py      a staged program without its stage bonuses (the paper's stepwise-reward baselines)
    cache.py         LLM responses on disk, keyed by (backend, model, prompt hash): reproducible offline
    backends.py      who writes the plan and the program: an OpenAI-compatible chat endpoint, or the compiler
    sandbox.py       runs an untrusted program over state traces in a resource-limited child process
    gate.py          static + runtime + demo checks that every program passes before it is used
    service.py       plan, write, gate, retry with the gate's reason
    label.py         rewards and stages of stored episodes from a gated program (the KMV-MAE reward head's labels)
    success_key.py   rewards on a driver without task state (a real robot): a person's success key

Imports run one way: prompts <- compiler <- hand_rewards <- backends <- service <- label; sandbox <- gate <- service.
"""
