"""take_umbrella_out_of_stand by hand: reach the handle, then raise the umbrella's bottom above the stand's rim."""

LIFT_M = 0.3      # rise of the umbrella's bottom over the rim that counts as fully lifted here


def reward(state):
    if state.flag("lifted.umbrella"):
        return 3.0 + math.exp(-float(np.linalg.norm(state.pos("umbrella") - state.pos("lift_goal")))), 2
    if state.flag("grasped.umbrella"):
        rise = min(max((state["umbrella.bottom_z"] - state["stand.rim_z"]) / LIFT_M + 1.0, 0.0), 1.0)
        return 1.0 + rise, 1
    return math.exp(-float(np.linalg.norm(state.pos("gripper") - state.pos("umbrella_handle")))), 0
