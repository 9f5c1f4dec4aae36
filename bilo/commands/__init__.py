"""bilo's own sub-commands, registered in the ``bilo.commands`` entry-point group like any other."""
