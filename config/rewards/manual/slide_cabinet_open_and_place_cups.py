"""slide_cabinet_open_and_place_cups by hand: reach the left handle, slide the door (its travel), reach the cup,
lift it, carry it into the left compartment."""

DOOR_OPEN_M = 0.2


def reward(state):
    grip, cup, room = state.pos("gripper"), state.pos("cup"), state.pos("left_compartment")
    if state.flag("in.cup.left_compartment"):
        return 6.0 + state["gripper.open"], 5
    if state.flag("lifted.cup"):
        return 4.0 + math.exp(-float(np.linalg.norm(cup - room))), 4
    if state.flag("grasped.cup"):
        return 3.0 + math.exp(-abs(state["cup.z"] - state["left_compartment.z"])), 3
    if state.flag("open.left_door"):
        return 2.0 + math.exp(-float(np.linalg.norm(grip - cup))), 2
    if state.flag("grasped.left_handle"):
        return 1.0 + min(max(state["left_door.q"] / DOOR_OPEN_M, 0.0), 1.0), 1
    return math.exp(-float(np.linalg.norm(grip - state.pos("left_handle")))), 0
