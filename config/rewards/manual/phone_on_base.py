"""phone_on_base by hand: MV-MWM's own shaping of this task."""


def reward(state):
    phone = state.pos("phone")
    to_base = float(np.linalg.norm(phone - state.pos("base")))
    if state.flag("on.phone.base"):
        return 3.0 + math.exp(-to_base), 2
    if state.flag("grasped.phone"):
        return 1.0 + math.exp(-to_base), 1
    return math.exp(-float(np.linalg.norm(state.pos("gripper") - phone))), 0
