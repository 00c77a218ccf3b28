"""put_rubbish_in_bin by hand: reach the rubbish, carry it over the bin (horizontal distance: it is dropped from
above), then pay for an open gripper once it is in."""


def reward(state):
    if state.flag("in.rubbish.bin"):
        return 3.0 + state["gripper.open"], 2
    if state.flag("grasped.rubbish"):
        dx = state["rubbish.x"] - state["bin.x"]
        dy = state["rubbish.y"] - state["bin.y"]
        return 1.0 + math.exp(-math.sqrt(dx * dx + dy * dy)), 1
    return math.exp(-float(np.linalg.norm(state.pos("gripper") - state.pos("rubbish")))), 0
