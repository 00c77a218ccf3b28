"""Furniture for the long-horizon tasks, generated as URDF text (its joints and frames: ``sim/frames.py``).

PyBullet ships no drawers, cabinets or shoe boxes, so each piece is written here as a URDF string from box
primitives and loaded with :func:`load_urdf_text`. Every piece is designed for the project's top-down
gripper with a fixed yaw (end-effector delta xyz + gripper, the MV-MWM action space; the fingers close along
world y): handles are thin vertical plates (thin along y) that the fingers close on from above, and parts
move along straight lines (drawer, door) or an arc (lid) that the expert follows with the handle held.

    drawer cabinet   three drawers, only the middle one slides; T-shaped handle whose cross bar the
                     closed fingers hook behind, so pulling does not depend on friction
    sliding cabinet  low chest, two compartments under two top doors; the left door slides over the
                     fixed right one, pushed sideways by the fingers closed on its fin handle
    shoe box         lid hinged on the back edge with a drop handle pinned to its front edge, so the held
                     handle stays level while the lid turns
    bookshelf, bins  static

Frames: each piece's front (its handle side, where drawers come out) faces its local -x; z up; origin on the
floor of the piece (so placing it at the table-top height puts it on the table). A task places a piece with
yaw ~0 to face the robot, or ~pi to face the front camera with the robot reaching over it. Joint
conventions, in the units of the task-state interface:

    drawer cabinet     ``middle_drawer`` prismatic, q in metres, 0 = closed, > 0 = pulled out towards local -x
    sliding cabinet    ``left_door`` prismatic, q in metres, 0 = closed, > 0 = slid towards -y (over the
                       right door, which is fixed)
    shoe box           ``lid`` revolute about the back (+x) edge (local +y axis), q in rad, 0 = closed,
                       pi/2 = standing up; ``lid_handle`` revolute on the lid's front edge (free)
    bookshelf, bins    no joints

Measured facts this module relies on (design/FINDINGS.md, PyBullet): default joint motors must be replaced
by a weak VELOCITY_CONTROL motor that acts as friction; a lid needs its inertial origin at its centre;
links of one URDF do not collide with each other, so overlapping parts are fine; joint limits are soft.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from typing import Sequence

import numpy as np

Vec3 = tuple[float, float, float]

WOOD_RGBA = (0.62, 0.45, 0.30, 1.0)
DARK_WOOD_RGBA = (0.45, 0.31, 0.20, 1.0)
HANDLE_RGBA = (0.15, 0.15, 0.18, 1.0)
CARDBOARD_RGBA = (0.76, 0.62, 0.42, 1.0)
GREY_RGBA = (0.55, 0.57, 0.60, 1.0)
RED_RGBA = (0.80, 0.12, 0.10, 1.0)


# ---------------------------------------------------------------------------------------------------------
# URDF text building blocks
# ---------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Box:
    """One box primitive of a link: ``size`` (m) full extents, ``centre`` (m) in the link frame."""

    size: Vec3
    centre: Vec3
    rgba: tuple[float, float, float, float] = WOOD_RGBA
    collides: bool = True


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{v:.5f}" for v in values)


def _link_xml(name: str, boxes: Sequence[Box], mass_kg: float) -> str:
    """A link made of boxes; its inertial frame sits at the boxes' bounding-box centre (see FINDINGS: a lid
    whose inertial origin is off-centre swings badly)."""
    lo = np.min([np.subtract(b.centre, np.divide(b.size, 2)) for b in boxes], axis=0)
    hi = np.max([np.add(b.centre, np.divide(b.size, 2)) for b in boxes], axis=0)
    centre, extent = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)
    ixx = mass_kg * (extent[1] ** 2 + extent[2] ** 2) / 12
    iyy = mass_kg * (extent[0] ** 2 + extent[2] ** 2) / 12
    izz = mass_kg * (extent[0] ** 2 + extent[1] ** 2) / 12
    parts = [f'<link name="{name}">',
             f'<inertial><origin xyz="{_fmt(centre)}"/><mass value="{mass_kg:.4f}"/>'
             f'<inertia ixx="{ixx:.6f}" iyy="{iyy:.6f}" izz="{izz:.6f}" ixy="0" ixz="0" iyz="0"/></inertial>']
    for b in boxes:
        geometry = f'<origin xyz="{_fmt(b.centre)}"/><geometry><box size="{_fmt(b.size)}"/></geometry>'
        parts.append(f'<visual>{geometry}<material name="c{_fmt(b.rgba).replace(" ", "_")}">'
                     f'<color rgba="{_fmt(b.rgba)}"/></material></visual>')
        if b.collides:
            parts.append(f"<collision>{geometry}</collision>")
    parts.append("</link>")
    return "".join(parts)


def _joint_xml(name: str, kind: str, parent: str, child: str, origin: Vec3 = (0, 0, 0),
               axis: Vec3 = (1, 0, 0), limits: tuple[float, float] = (0.0, 0.0)) -> str:
    xml = f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>' \
          f'<origin xyz="{_fmt(origin)}"/>'
    if kind != "fixed":
        xml += f'<axis xyz="{_fmt(axis)}"/><limit lower="{limits[0]:.4f}" upper="{limits[1]:.4f}" ' \
               f'effort="100" velocity="2"/>'
    return xml + "</joint>"


def _robot_xml(name: str, links: Sequence[str], joints: Sequence[str]) -> str:
    return f'<?xml version="1.0"?><robot name="{name}">' + "".join(links) + "".join(joints) + "</robot>"


def open_box_walls(inner_x: float, inner_y: float, height: float, wall: float, rgba,
                   floor: bool = True, x0: float = 0.0, y0: float = 0.0, z0: float = 0.0) -> list[Box]:
    """Floor + four walls of an open-top box whose inner floor is centred at (x0, y0, z0 + wall)."""
    ox, oy = inner_x / 2 + wall / 2, inner_y / 2 + wall / 2
    zc = z0 + height / 2
    boxes = [
        Box((wall, inner_y + 2 * wall, height), (x0 - ox, y0, zc), rgba),
        Box((wall, inner_y + 2 * wall, height), (x0 + ox, y0, zc), rgba),
        Box((inner_x, wall, height), (x0, y0 - oy, zc), rgba),
        Box((inner_x, wall, height), (x0, y0 + oy, zc), rgba),
    ]
    if floor:
        boxes.append(Box((inner_x + 2 * wall, inner_y + 2 * wall, wall), (x0, y0, z0 + wall / 2), rgba))
    return boxes


# ---------------------------------------------------------------------------------------------------------
# The pieces
# ---------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class DrawerCabinetGeometry:
    """Three stacked drawers; only the middle one slides (the others are decoration with visual handles)."""

    width_m: float = 0.30          # along y
    depth_m: float = 0.22          # along x
    drawer_height_m: float = 0.075
    wall_m: float = 0.012
    handle_reach_m: float = 0.11   # how far the middle drawer's T-handle sticks out towards the robot
    handle_height_m: float = 0.035
    handle_thickness_m: float = 0.014
    handle_bar_width_m: float = 0.05   # the T's cross bar, wider than the closed fingers' gap
    max_open_m: float = 0.19

    @property
    def height_m(self) -> float:
        return 3 * self.drawer_height_m + 2 * self.wall_m

    @property
    def middle_drawer_floor_z_m(self) -> float:
        """Height of the middle drawer's inner floor above the cabinet's floor."""
        return self.wall_m + self.drawer_height_m + 2 * 0.006

    @property
    def middle_handle_z_m(self) -> float:
        return self.wall_m + 1.5 * self.drawer_height_m

    @property
    def drawer_inner_width_m(self) -> float:
        return self.width_m - 2 * self.wall_m - 0.01

    @property
    def drawer_inner_depth_m(self) -> float:
        return self.depth_m - self.wall_m - 0.02

    @property
    def drawer_side_height_m(self) -> float:
        return self.drawer_height_m - 0.02

    @property
    def drawer_origin_x_m(self) -> float:
        """x of the middle drawer's link frame (its floor centre) in the cabinet frame when closed."""
        return -self.depth_m / 2 + self.wall_m + 0.01 + self.drawer_inner_depth_m / 2

    def drawer_interior_local(self) -> tuple[Vec3, Vec3]:
        """(low, high) corners of the middle drawer's inside, in the drawer's link frame."""
        half_d, half_w = self.drawer_inner_depth_m / 2, self.drawer_inner_width_m / 2 - 0.008
        return (-half_d, -half_w, 0.006), (half_d - 0.012, half_w, self.drawer_side_height_m + 0.01)


def drawer_cabinet_urdf(g: DrawerCabinetGeometry = DrawerCabinetGeometry()) -> str:
    """Carcass (base link) + ``middle_drawer`` on a prismatic joint ``middle_drawer`` pulling out along -x.

    The middle drawer's handle is a T seen from above: a thin vertical stem the fingers close on, ending in a
    cross bar that the closed fingers hook behind, so pulling does not rely on friction (a friction grasp
    on a bare fin let the fingers spread and lose contact while pulling). The other drawers' handles are
    visual only so that the hand, 21 cm wide, can pass in front of them.
    """
    w, d, h, t, dh = g.width_m, g.depth_m, g.height_m, g.wall_m, g.drawer_height_m
    carcass = [
        Box((d, t, h), (0, -w / 2 + t / 2, h / 2)),
        Box((d, t, h), (0, w / 2 - t / 2, h / 2)),
        Box((t, w, h), (d / 2 - t / 2, 0, h / 2)),
        Box((d, w, t), (0, 0, t / 2)),
        Box((d, w, t), (0, 0, h - t / 2)),
        Box((d, w - 2 * t, 0.006), (0, 0, t + dh)),            # shelf under the middle drawer
        Box((d, w - 2 * t, 0.006), (0, 0, t + 2 * dh)),        # shelf above it
    ]
    # Fixed decorative drawer fronts for the top and bottom drawers.
    for z in (t + dh / 2, t + 2.5 * dh):
        carcass.append(Box((0.012, w - 2 * t - 0.004, dh - 0.006), (-d / 2 + 0.006, 0, z), DARK_WOOD_RGBA))
        carcass.append(Box((0.012, 0.10, 0.014), (-d / 2 - 0.006, 0, z), HANDLE_RGBA, collides=False))
    inner_w, inner_d = g.drawer_inner_width_m, g.drawer_inner_depth_m
    z_floor = t + dh + 0.006
    side_h = g.drawer_side_height_m
    drawer = [
        Box((inner_d, inner_w, 0.006), (0, 0, 0.003), DARK_WOOD_RGBA),                           # floor
        Box((0.012, inner_w, side_h), (inner_d / 2 - 0.006, 0, side_h / 2), DARK_WOOD_RGBA),       # back
        Box((inner_d, 0.008, side_h), (0, -inner_w / 2 + 0.004, side_h / 2), DARK_WOOD_RGBA),
        Box((inner_d, 0.008, side_h), (0, inner_w / 2 - 0.004, side_h / 2), DARK_WOOD_RGBA),
        Box((0.012, w - 2 * t - 0.004, dh - 0.006), (-inner_d / 2 - 0.006, 0, (dh - 0.006) / 2 - 0.003),
            DARK_WOOD_RGBA),                                                                       # front
        Box((g.handle_reach_m, g.handle_thickness_m, g.handle_height_m),
            (-inner_d / 2 - 0.012 - g.handle_reach_m / 2, 0, g.middle_handle_z_m - z_floor), HANDLE_RGBA),
        Box((0.012, g.handle_bar_width_m, g.handle_height_m),
            (-inner_d / 2 - 0.012 - g.handle_reach_m + 0.006, 0, g.middle_handle_z_m - z_floor), HANDLE_RGBA),
    ]
    drawer_origin = (g.drawer_origin_x_m, 0, z_floor)
    links = [_link_xml("carcass", carcass, 8.0), _link_xml("middle_drawer", drawer, 0.4)]
    joints = [_joint_xml("middle_drawer", "prismatic", "carcass", "middle_drawer", drawer_origin,
                         axis=(-1, 0, 0), limits=(0.0, g.max_open_m))]
    return _robot_xml("drawer_cabinet", links, joints)


FINGER_HALF_DEPTH_M = 0.0175  # Panda finger pads are 3.5 cm deep along the hand's x axis


def drawer_handle_local(g: DrawerCabinetGeometry) -> Vec3:
    """Grasp point on the middle drawer's T-handle stem (closed drawer), cabinet frame: the fingers sit just
    behind the cross bar, far enough out that the 8 cm thick hand clears the carcass front above."""
    x_bar = g.drawer_origin_x_m - g.drawer_inner_depth_m / 2 - 0.012 - g.handle_reach_m + 0.012
    return (x_bar + FINGER_HALF_DEPTH_M + 0.003, 0.0, g.middle_handle_z_m)


@dataclasses.dataclass(frozen=True)
class SlidingCabinetGeometry:
    """A low chest with two compartments (left = +y, right = -y) under two top doors. The left door slides
    towards -y over the right one; the right door is fixed. Doors on top, not in front, because the
    top-down hand can only put a cup in from above; the chest is low so that the hand, releasing the cup
    just above the floor, stays above the doors."""

    width_m: float = 0.40
    depth_m: float = 0.20
    height_m: float = 0.08
    wall_m: float = 0.012
    handle_height_m: float = 0.045
    handle_length_m: float = 0.07   # along x
    handle_thickness_m: float = 0.014
    max_slide_m: float = 0.21

    @property
    def compartment_width_m(self) -> float:
        return (self.width_m - 3 * self.wall_m) / 2

    @property
    def doors_top_z_m(self) -> float:
        """Top of the left door's plate (it rides 1.2 cm above the carcass)."""
        return self.height_m + 0.012 + 0.01

    def left_compartment_local(self) -> tuple[Vec3, Vec3]:
        """(low, high) corners of the left compartment's inside, cabinet frame."""
        t = self.wall_m
        return ((-self.depth_m / 2 + t, t / 2, t), (self.depth_m / 2 - t, self.width_m / 2 - t, self.height_m))


def sliding_cabinet_urdf(g: SlidingCabinetGeometry = SlidingCabinetGeometry()) -> str:
    w, d, h, t = g.width_m, g.depth_m, g.height_m, g.wall_m
    carcass = open_box_walls(d - 2 * t, w - 2 * t, h, t, WOOD_RGBA)
    carcass.append(Box((d - 2 * t, t, h - t), (0, 0, t + (h - t) / 2)))                  # divider
    half = w / 2
    right_door = Box((d, half, 0.01), (0, -half / 2, h + 0.005), DARK_WOOD_RGBA)
    carcass.append(right_door)
    carcass.append(Box((0.05, 0.012, 0.02), (0, -half / 2 - 0.06, h + 0.02), HANDLE_RGBA, collides=False))
    # Left door sits 1.2 cm higher so that, slid over the right door, it rests above it.
    door = [
        Box((d, half, 0.01), (0, 0, 0.005), DARK_WOOD_RGBA),
        Box((g.handle_length_m, g.handle_thickness_m, g.handle_height_m),
            (0, half / 2 - 0.035, 0.01 + g.handle_height_m / 2), HANDLE_RGBA),
    ]
    links = [_link_xml("carcass", carcass, 8.0), _link_xml("left_door", door, 0.3)]
    joints = [_joint_xml("left_door", "prismatic", "carcass", "left_door", (0, half / 2, h + 0.012),
                         axis=(0, -1, 0), limits=(0.0, g.max_slide_m))]
    return _robot_xml("sliding_cabinet", links, joints)


def sliding_handle_local(g: SlidingCabinetGeometry) -> Vec3:
    """Grasp point on the left door's fin with the door closed, cabinet frame."""
    half = g.width_m / 2
    return (0.0, half / 2 + half / 2 - 0.035, g.doors_top_z_m + 0.6 * g.handle_height_m)


@dataclasses.dataclass(frozen=True)
class ShoeBoxGeometry:
    """Open-top box with a lid hinged along its back (+x) top edge, and a drop handle pinned to the lid's front
    edge (joint ``lid_handle``, axis y). The top-down fingers close on the handle, which then keeps its world
    orientation while the lid turns about both pins; a handle fixed to the lid would have to turn between the
    finger pads, and measured that way the pads wedged open or slipped before the lid got past ~80 deg."""

    inner_x_m: float = 0.15
    inner_y_m: float = 0.26
    height_m: float = 0.06
    wall_m: float = 0.01
    lid_thickness_m: float = 0.01
    overhang_m: float = 0.015
    handle_length_m: float = 0.05
    handle_height_m: float = 0.02
    handle_thickness_m: float = 0.014

    @property
    def lid_length_m(self) -> float:
        return self.inner_x_m + 2 * self.wall_m + self.overhang_m

    @property
    def hinge_local(self) -> Vec3:
        return (self.inner_x_m / 2 + self.wall_m, 0.0, self.height_m)

    @property
    def handle_grasp_offset_m(self) -> float:
        """How far in front of the handle's pin (along -x, handle level) the fingers close."""
        return self.handle_length_m * 0.6


def shoe_box_urdf(g: ShoeBoxGeometry = ShoeBoxGeometry()) -> str:
    t = g.wall_m
    body = open_box_walls(g.inner_x_m, g.inner_y_m, g.height_m, t, CARDBOARD_RGBA)
    lid_len = g.lid_length_m
    lid = [Box((lid_len, g.inner_y_m + 2 * t + 0.01, g.lid_thickness_m),
               (-lid_len / 2, 0, g.lid_thickness_m / 2), (0.70, 0.52, 0.32, 1.0))]
    handle = [Box((g.handle_length_m, g.handle_thickness_m, g.handle_height_m), (-g.handle_length_m / 2, 0, 0),
                  HANDLE_RGBA)]
    links = [_link_xml("box", body, 2.0), _link_xml("lid", lid, 0.12), _link_xml("lid_handle", handle, 0.01)]
    # The lid points from the hinge towards -x; a rotation about +y by q lifts that edge to (-cos q, sin q).
    joints = [_joint_xml("lid", "revolute", "box", "lid", g.hinge_local, axis=(0, 1, 0), limits=(0.0, 2.2)),
              _joint_xml("lid_handle", "revolute", "lid", "lid_handle", (-lid_len, 0, g.lid_thickness_m / 2),
                         axis=(0, 1, 0), limits=(-2.2, 0.3))]
    return _robot_xml("shoe_box", links, joints)


def lid_pin_local(g: ShoeBoxGeometry, lid_q_rad: float) -> np.ndarray:
    """The handle's pin (lid front edge, mid-thickness), box frame, at lid angle ``lid_q_rad``."""
    c, s = math.cos(lid_q_rad), math.sin(lid_q_rad)
    half_t, r = g.lid_thickness_m / 2, g.lid_length_m
    # (-r, 0, half_t) in the lid frame, rotated about +y by q.
    return np.array(g.hinge_local) + np.array([-r * c + half_t * s, 0.0, r * s + half_t * c])


def lid_handle_grasp_local(g: ShoeBoxGeometry, lid_q_rad: float) -> np.ndarray:
    """Where the fingers hold the handle (kept horizontal by the grasp), box frame, at lid angle q."""
    return lid_pin_local(g, lid_q_rad) + (-g.handle_grasp_offset_m, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class BookshelfGeometry:
    """Two-level open shelf; the top shelf is the top board, with a low rim so books stay on it."""

    width_m: float = 0.40
    depth_m: float = 0.20
    height_m: float = 0.20
    board_m: float = 0.015
    rim_m: float = 0.015


def bookshelf_urdf(g: BookshelfGeometry = BookshelfGeometry()) -> str:
    w, d, h, t = g.width_m, g.depth_m, g.height_m, g.board_m
    boxes = [
        Box((d, t, h), (0, -w / 2 + t / 2, h / 2)),
        Box((d, t, h), (0, w / 2 - t / 2, h / 2)),
        Box((t, w, h), (d / 2 - t / 2, 0, h / 2), DARK_WOOD_RGBA),
        Box((d, w, t), (0, 0, t / 2)),
        Box((d, w, t), (0, 0, h / 2)),
        Box((d, w, t), (0, 0, h - t / 2)),                           # the top shelf
        Box((0.01, w, g.rim_m), (-d / 2 + 0.005, 0, h + g.rim_m / 2), DARK_WOOD_RGBA),
        Box((0.01, w, g.rim_m), (d / 2 - 0.005, 0, h + g.rim_m / 2), DARK_WOOD_RGBA),
    ]
    return _robot_xml("bookshelf", [_link_xml("shelf", boxes, 6.0)], [])


def container_urdf(inner_x_m: float, inner_y_m: float, height_m: float, wall_m: float = 0.01,
                   rgba=GREY_RGBA, name: str = "container") -> str:
    """An open-top bin (one link)."""
    return _robot_xml(name, [_link_xml("bin", open_box_walls(inner_x_m, inner_y_m, height_m, wall_m, rgba),
                                       1.5)], [])


# ---------------------------------------------------------------------------------------------------------
# Loading (joint, frame and contact helpers: sim/frames.py)
# ---------------------------------------------------------------------------------------------------------


def load_urdf_text(pb, urdf_text: str, position: Vec3, yaw_rad: float = 0.0, fixed: bool = True) -> int:
    """Load URDF text into ``pb`` (a BulletClient) and return the body id. PyBullet reads URDF only from files, so the
    text goes through a temporary file that is removed at once."""
    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="robohorizon_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(urdf_text)
        orientation = pb.getQuaternionFromEuler((0.0, 0.0, yaw_rad))
        return pb.loadURDF(path, position, orientation, useFixedBase=fixed)
    finally:
        os.unlink(path)
