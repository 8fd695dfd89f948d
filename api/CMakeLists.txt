# api: filled in by its module
