"""vlm-case: context-adaptive safety envelopes for autonomous driving (VLM-CASE).

The pipeline, one package per stage: ``context`` (scene labels, prompt, parser, mapping
Phi) -> ``envelope`` (the CASE safety maths) -> ``control`` (the controllers), with ``sim``
(routes, vehicle, lead, camera) beside them; ``loop`` composes a run from the configuration
tree (``config``); ``dataset`` renders and loads the scene-context dataset; ``experiments``
and ``analysis`` sit above; ``cli`` on top. Lower layers never import higher ones.
"""

__version__ = "0.1.0"
