"""put_books_on_bookshelf by hand: for each book, reach it and carry it to the top shelf."""


def reward(state):
    shelf = state.pos("top_shelf")
    book1, book2 = state.pos("book1"), state.pos("book2")
    if state.flag("on.book1.top_shelf") and state.flag("on.book2.top_shelf"):
        return 5.0 + math.exp(-float(np.linalg.norm(book2 - shelf))), 4
    if state.flag("on.book2.top_shelf"):
        return 4.0, 4
    if state.flag("grasped.book2"):
        return 3.0 + math.exp(-float(np.linalg.norm(book2 - shelf))), 3
    if state.flag("on.book1.top_shelf"):
        return 2.0 + math.exp(-float(np.linalg.norm(state.pos("gripper") - book2))), 2
    if state.flag("grasped.book1"):
        return 1.0 + math.exp(-float(np.linalg.norm(book1 - shelf))), 1
    return math.exp(-float(np.linalg.norm(state.pos("gripper") - book1))), 0
