from genexplore.cli import entry

entry()
