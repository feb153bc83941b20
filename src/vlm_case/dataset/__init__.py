"""The scene-context dataset: rendered front-camera frames with their four labels.

* :mod:`.grid` — the label grid and the stratified train / validation / test allocation.
* :mod:`.plan` — what each frame shows (route, pose, lead, conditions), a pure function of
  the dataset's size and seed.
* :mod:`.records` — the JSONL label files (the paper's published format) and their loader.
* :mod:`.render` — rendering a planned dataset with several workers, resumably.
"""
