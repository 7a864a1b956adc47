"""`motiongraph edit`: the scene-design editor in the browser (the paper's interactive tool)."""
