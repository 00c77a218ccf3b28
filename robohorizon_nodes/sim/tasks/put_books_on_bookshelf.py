"""put_books_on_bookshelf (RLBench ``put_books_on_bookshelf.py``, paper horizon 4): pick up 2 books and place
them on the top shelf.

Analogue: a two-level bookshelf (``sim/articulated.py``) whose top shelf is its top board, with a low rim
front and back; two books lie flat on the table in front of it, spines along world x so the top-down fingers
span their width. The books go onto the top shelf lying flat, side by side (a top-down hand cannot slide
books upright into a covered shelf). The seed sets the shelf's place and yaw and each book's place and yaw.

Stages: grasp book1 -> book1 on the top shelf -> grasp book2 -> book2 on the top shelf.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import articulated as art
from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.placement import random_side
from robohorizon_nodes.sim.shapes import box, create_body
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.waypoints import pick_and_place

SHELF = art.BookshelfGeometry()
BOOK_HALF_M = (0.07, 0.025, 0.0125)     # length (x), width (y, what the fingers span), thickness
BOOK_MASS_KG = 0.12
BOOKS = ("book1", "book2")
BOOK_COLOURS = {"book1": (0.55, 0.12, 0.15, 1.0), "book2": (0.12, 0.35, 0.25, 1.0)}
SHELF_SLOT_Y_M = {"book1": 0.08, "book2": -0.08}   # where on the top shelf each book goes (shelf frame)


class PutBooksOnBookshelf(Task):
    spec = TaskSpec(
        name="put_books_on_bookshelf",
        horizon=4,
        descriptions=("put books on bookshelf", "pick up 2 books and place them on the top shelf",
                      "put the two books on the top shelf of the bookshelf", "move both books from the table onto "
                      "the top shelf", "grasp each book and leave it lying on the top shelf"),
        objects=("bookshelf", "top_shelf") + BOOKS,
        conditions=(
            "Graspable objects are book1 and book2.",
            "A book is considered grasped when both fingers touch it while the gripper is closed.",
            "A book is considered on the top shelf when it lies on the top shelf's board, released.",
            "The task is considered successful when book1 and book2 are both on the top shelf.",
        ),
        success_text="All the books are placed on top of the shelf.",
        stages=(
            Stage("grasp_book1", "grasp book1", done_when=("grasped.book1",), reach=("gripper", "book1")),
            Stage("place_book1", "place book1 on the top shelf", done_when=("on.book1.top_shelf",),
                  reach=("book1", "top_shelf")),
            Stage("grasp_book2", "grasp book2", done_when=("grasped.book2",), reach=("gripper", "book2")),
            Stage("place_book2", "place book2 on the top shelf", done_when=("on.book2.top_shelf",),
                  reach=("book2", "top_shelf")),
        ),
        max_steps=300,
        state_interface=gripper_interface()
        + object_interface("bookshelf", "the bookshelf's floor centre")
        + object_interface("top_shelf", "centre of the top shelf's upper surface")
        + object_interface("book1", "centre of book1") + object_interface("book2", "centre of book2")
        + predicate_interface(("grasped.book1", "book1 is held by both fingers"),
                              ("grasped.book2", "book2 is held by both fingers"),
                              ("on.book1.top_shelf", "book1 lies on the top shelf, released"),
                              ("on.book2.top_shelf", "book2 lies on the top shelf, released")),
    )
    success_when = tuple(f"on.{name}.top_shelf" for name in BOOKS)

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        shelf_xy = (rng.uniform(0.10, 0.16), rng.uniform(-0.10, 0.10))
        self.bodies["bookshelf"] = art.load_urdf_text(pb, art.bookshelf_urdf(SHELF), (*shelf_xy, top),
                                                      rng.uniform(-0.15, 0.15))
        side = random_side(rng)      # which book lies on which side
        for name, y_sign in zip(BOOKS, (side, -side)):
            xy = (rng.uniform(-0.20, -0.10), shelf_xy[1] + y_sign * rng.uniform(0.08, 0.16))
            self.bodies[name] = create_body(pb, [box(BOOK_HALF_M, rgba=BOOK_COLOURS[name]),
                                                 box((BOOK_HALF_M[0] - 0.004, BOOK_HALF_M[1] + 0.0005,
                                                      BOOK_HALF_M[2] - 0.003), pos_m=(0.004, 0.0, 0.0),
                                                     rgba=(0.95, 0.93, 0.85, 1.0))],
                                            BOOK_MASS_KG, (*xy, top + BOOK_HALF_M[2] + 0.001),
                                            yaw_rad=rng.uniform(-0.3, 0.3),
                                            lateral_friction=scene.cfg.object_lateral_friction)

    def _top_shelf_local(self) -> tuple[float, float, float]:
        return (0.0, 0.0, SHELF.height_m)

    def entity_poses(self, scene):
        pb = scene.pb
        shelf_pos, shelf_yaw = frames.base_pose_xyz_yaw(pb, self.bodies["bookshelf"])
        poses = {"bookshelf": (shelf_pos, shelf_yaw),
                 "top_shelf": (frames.to_world(pb, self.bodies["bookshelf"], self._top_shelf_local()), shelf_yaw)}
        for name in BOOKS:
            poses[name] = frames.base_pose_xyz_yaw(pb, self.bodies[name])
        return poses

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        out = {}
        half_x, half_y = SHELF.depth_m / 2, SHELF.width_m / 2
        for name in BOOKS:
            grasped = self.grasped(scene, name)
            local = frames.to_local(scene.pb, self.bodies["bookshelf"], position(state, name))
            lying = SHELF.height_m < local[2] < SHELF.height_m + 2 * BOOK_HALF_M[2] + 0.01
            on = abs(local[0]) < half_x and abs(local[1]) < half_y and lying and not grasped
            out[f"grasped.{name}"] = float(grasped)
            out[f"on.{name}.top_shelf"] = float(on)
        return out

    def expert_waypoints(self, scene) -> list[Waypoint]:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        # Carry with the book's underside well above the shelf's rim.
        carry_z = top + SHELF.height_m + SHELF.rim_m + 2 * BOOK_HALF_M[2] + 0.05
        waypoints: list[Waypoint] = []
        for name in BOOKS:
            grasp = np.asarray(pb.getBasePositionAndOrientation(self.bodies[name])[0]) + (0.0, 0.0, 0.002)
            release = frames.to_world(pb, self.bodies["bookshelf"],
                                   (0.0, SHELF_SLOT_Y_M[name], SHELF.height_m + BOOK_HALF_M[2] + 0.012))
            waypoints += pick_and_place(grasp, release, carry_z)
        return waypoints
