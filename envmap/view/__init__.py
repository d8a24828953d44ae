"""``envmap view``: a local, offline browser viewer for probes, mip chains and shading
scenes (:mod:`.server`; the items of the command line in :mod:`.items`, the data the
page asks for in :mod:`.payloads`, the page in ``static/``), and the notebook reprs
(:mod:`.notebook`).  Every number the page shows is computed here by envmap; the page
only displays and tone maps (docs/view.md)."""
