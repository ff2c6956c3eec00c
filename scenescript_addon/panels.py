"""(to be written)"""


def register():
    pass


def unregister():
    pass
