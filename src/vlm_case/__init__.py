"""vlm-case: context-adaptive safety envelopes for autonomous driving (VLM-CASE).

The pipeline, one package per stage: ``context`` (scene labels, prompt, parser, mapping
Phi) -> ``envelope`` (the CASE safety maths) -> ``control`` -> ``sim`` -> ``experiments``;
``cli`` sits on top. Lower layers never import higher ones.
"""

__version__ = "0.1.0"
