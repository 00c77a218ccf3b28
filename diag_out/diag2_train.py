"""Small BC experiment: replay copy in /tmp, BCLearner updates on demo-only batches, eval on held-out seeds."""
import argparse, json, time, numpy as np, torch
torch.set_num_threads(1)
from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.act.bc_agent import BCConfig, BCLearner, BCPolicy
from robohorizon_nodes.sim.env import RoboHorizonEnv
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.evaluate import evaluate
p = argparse.ArgumentParser()
p.add_argument("--pe", type=int, default=1); p.add_argument("--updates", type=int, default=2500)
p.add_argument("--eval", type=int, default=20); p.add_argument("--train-eval", type=int, default=0)
p.add_argument("--tag", default="x"); p.add_argument("--clean", type=int, default=0); p.add_argument("--seed", type=int, default=0)
a = p.parse_args()
rcfg = load_section("replay", preset="cpu", overrides={"resolution": 64, "verify_on_open": False, "prioritize_ends": bool(a.pe)})
rp = Replay("/tmp/diag_replay", rcfg, None, KeyHorizonSegmenter.from_config(load_section("sense")), 0.02, seed=a.seed)
cfg = BCConfig()
L = BCLearner(cfg, (16, 128), seed=a.seed)
t0 = time.time()
for u in range(1, a.updates + 1):
    m = L.update(rp.sample(demo_only=True, clean=bool(a.clean)))
    if u % 500 == 0:
        print(f"[{a.tag}] upd {u} bc_loss {m['bc_loss']:.3f} mse {m['bc_mse']:.4f} {time.time()-t0:.0f}s", flush=True)
pol = BCPolicy(cfg, (16, 128), 0.02); pol.load_weights(L.export_policy())
enc = FrontEncoder.from_spec("/work/main/runs/pob/kmv_mae")
env = RoboHorizonEnv("phone_on_base", load_section("sim", preset="cpu", overrides={"resolution": 64}))
col = Collector(env, enc, pol)
res = {"tag": a.tag, "clean": a.clean, "pe": a.pe, "updates": a.updates, "train_s": time.time() - t0}
r = evaluate(col, list(range(10000, 10000 + a.eval)))
res |= {"heldout_success": r["success_rate"], "heldout_stage1": r["stage_reached"][0], "heldout_n": a.eval}
if a.train_eval:
    r2 = evaluate(col, list(range(0, a.train_eval)))
    res |= {"train_success": r2["success_rate"], "train_stage1": r2["stage_reached"][0], "train_n": a.train_eval}
res["total_s"] = time.time() - t0
print("RESULT", json.dumps(res), flush=True)
