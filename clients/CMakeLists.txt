# clients: filled in by its module
