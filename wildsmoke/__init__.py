"""wildsmoke: a dynamic 3D smoke asset from a single video in the wild.

Layers (see ``wildsmoke/README.md``): pure numerics (``imaging``, ``metrics``,
``masks``, ``dehaze``, ``extract``) <- formats and configs (``io``, ``config``)
<- the thin Snakemake scripts and the ``wildsmoke`` CLI.
"""

__version__ = "0.1.0"
