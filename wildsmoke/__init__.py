"""wildsmoke: a dynamic 3D smoke asset from a single video in the wild.

One subpackage per phase of the paper (``wildsmoke/README.md`` maps them); ``io`` and ``config``
read and write, the numerics do not; the thin Snakemake scripts and the ``wildsmoke`` CLI call them.
"""

__version__ = "0.1.0"
