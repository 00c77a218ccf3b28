"""The task registry: name -> Task subclass. Add a task by importing its class here and adding it to TASKS.

Map of the package: one module per task, named as the task (its docstring opens with the RLBench or FurnitureBench
task it stands for and the paper's horizon), in registry order:
    short, horizon 2    phone_on_base, take_umbrella_out_of_stand, put_rubbish_in_bin, stack_wine
    long, RLBench       take_shoes_out_of_box (5), put_shoes_in_box (5), empty_container (6),
                        put_books_on_bookshelf (4), put_item_in_drawer (4), slide_cabinet_open_and_place_cups (5)
    FurnitureBench      lamp (7), round_table (8), cabinet (11): PyBullet analogues of the assembly tasks
    shoe_box.py         the box and shoes that take_shoes_out_of_box and put_shoes_in_box share
"""

from __future__ import annotations

from robohorizon_nodes.sim.task import Task
from robohorizon_nodes.sim.tasks.cabinet import Cabinet
from robohorizon_nodes.sim.tasks.empty_container import EmptyContainer
from robohorizon_nodes.sim.tasks.lamp import Lamp
from robohorizon_nodes.sim.tasks.phone_on_base import PhoneOnBase
from robohorizon_nodes.sim.tasks.put_books_on_bookshelf import PutBooksOnBookshelf
from robohorizon_nodes.sim.tasks.put_item_in_drawer import PutItemInDrawer
from robohorizon_nodes.sim.tasks.put_rubbish_in_bin import PutRubbishInBin
from robohorizon_nodes.sim.tasks.round_table import RoundTable
from robohorizon_nodes.sim.tasks.put_shoes_in_box import PutShoesInBox
from robohorizon_nodes.sim.tasks.slide_cabinet_open_and_place_cups import SlideCabinetOpenAndPlaceCups
from robohorizon_nodes.sim.tasks.stack_wine import StackWine
from robohorizon_nodes.sim.tasks.take_shoes_out_of_box import TakeShoesOutOfBox
from robohorizon_nodes.sim.tasks.take_umbrella_out_of_stand import TakeUmbrellaOutOfStand

TASKS: dict[str, type[Task]] = {
    "phone_on_base": PhoneOnBase,
    "take_umbrella_out_of_stand": TakeUmbrellaOutOfStand,
    "put_rubbish_in_bin": PutRubbishInBin,
    "stack_wine": StackWine,
    "take_shoes_out_of_box": TakeShoesOutOfBox,
    "put_shoes_in_box": PutShoesInBox,
    "empty_container": EmptyContainer,
    "put_books_on_bookshelf": PutBooksOnBookshelf,
    "put_item_in_drawer": PutItemInDrawer,
    "slide_cabinet_open_and_place_cups": SlideCabinetOpenAndPlaceCups,
    # The paper's FurnitureBench assembly tasks (Appendix "FurnitureBench Tasks"), PyBullet analogues.
    "lamp": Lamp,
    "round_table": RoundTable,
    "cabinet": Cabinet,
}


def task_names() -> list[str]:
    return list(TASKS)


class UnknownTaskError(ValueError, KeyError):
    """A task name the registry does not hold (a ValueError for bad input; a KeyError as a failed lookup)."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0])


def task_class(name: str) -> type[Task]:
    """The registered Task subclass of ``name``; the one place an unknown task name is reported."""
    if name not in TASKS:
        raise UnknownTaskError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]


def make_task(name: str) -> Task:
    return task_class(name)()
